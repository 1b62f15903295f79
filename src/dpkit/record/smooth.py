"""The ``smooth`` scripted expert: mouse-like, continuous, velocity- and
acceleration-limited pushing, with demonstrated error recovery (the seed's dataset 3).

A push is a list of legs, each a sub-goal for the cube. The strategy decides the
first leg: ``forward_sideways`` pushes the cube to the target's x first, then
sideways; ``sideways_forward`` the other way round; ``direct`` when the cube starts
almost on the line to the target. Within a leg the push direction is recomputed
every step from the cube to the leg's goal, which steers the cube back when it
drifts. Recovery is demonstrated on purpose: with some probability the cube is
first nudged sideways out of the start region, or pushed past the target and
brought back, so the data covers the "belts" around both regions (docs/data-quality.md,
error handling).
"""

from __future__ import annotations

import numpy as np

from dpkit.envs.config import PushCubeConfig
from dpkit.record.geometry import CONTACT, approach_point, in_contact, pursuit_aim, size_offset, unit

STRAIGHT_TOL = 0.04   # |dy| below this: the cube is already on the line to the target
LATE_STEP = 110       # a demonstrated overshoot is skipped when its leg starts later


class SmoothExpert:
    name = "smooth"

    def __init__(self, cfg: PushCubeConfig, rng: np.random.Generator, fast: bool = False,
                 p_nudge: float = 0.25, p_overshoot: float = 0.3):
        self.cfg = cfg
        self.rng = rng
        self.fast = fast
        self.p_nudge = 0.0 if fast else p_nudge
        self.p_overshoot = 0.0 if fast else p_overshoot
        self.grow = size_offset(cfg.cube_size)

    def reset(self, obs: dict) -> None:
        rng, cfg = self.rng, self.cfg
        c0 = np.asarray(obs["cube_pose"][:2], dtype=np.float64)
        t = np.asarray(cfg.target, dtype=np.float64)
        if abs(c0[1] - t[1]) < STRAIGHT_TOL:
            self.strategy = "direct"
            legs = []
        elif rng.random() < 0.5:
            self.strategy = "forward_sideways"
            legs = [np.array([t[0], c0[1]])]
        else:
            self.strategy = "sideways_forward"
            legs = [np.array([c0[0], t[1]])]
        self.events: list[str] = []
        self._overshoot_leg = -1
        if rng.random() < self.p_nudge:
            side = rng.choice([-1.0, 1.0])
            ny = float(np.clip(c0[1] + side * rng.uniform(0.03, 0.05), -0.37, 0.37))
            legs.insert(0, np.array([c0[0] + rng.uniform(-0.01, 0.02), ny]))
            self.events.append("nudge")
        final = t.copy()
        if rng.random() < self.p_overshoot:
            last_from = legs[-1] if legs else c0
            over = t + unit(t - last_from) * rng.uniform(0.025, 0.045)
            legs.append(over)
            self._overshoot_leg = len(legs) - 1
            self.events.append("overshoot")
        legs.append(final)
        self.legs = legs
        self.leg = 0
        self.leg_start = c0.copy()
        speed = rng.uniform(0.9, 1.15)
        self.v_push = (0.30 if self.fast else 0.15) * speed
        self.v_free = (0.50 if self.fast else 0.25) * speed
        self.a_max = 6.0 if self.fast else 1.5
        self.orbit = rng.uniform(0.072, 0.085)
        self.lookahead = rng.uniform(0.05, 0.07)
        self.cmd = np.asarray(obs["ee_pos"], dtype=np.float64).copy()
        self.vel = np.zeros(2)
        self.t = 0

    def _leg_done(self, cube: np.ndarray) -> bool:
        if self.leg >= len(self.legs) - 1:
            return False          # the final leg ends when the env reports success
        goal = self.legs[self.leg]
        u = unit(goal - self.leg_start)
        return float(np.dot(goal - cube, u)) < 0.006

    def act(self, obs: dict) -> np.ndarray:
        dt = self.cfg.dt
        ee = np.asarray(obs["ee_pos"], dtype=np.float64)
        cube = np.asarray(obs["cube_pose"][:2], dtype=np.float64)
        self.t += 1
        while self._leg_done(cube):
            self.leg += 1
            self.leg_start = cube.copy()
            if self.leg == self._overshoot_leg and self.t > LATE_STEP:
                self.leg += 1          # too late for a demonstrated overshoot: finish
                self.events.remove("overshoot")
        goal = self.legs[self.leg]
        to_goal = goal - cube
        dist = float(np.linalg.norm(to_goal))
        d = unit(pursuit_aim(self.leg_start, goal, cube, self.lookahead) - cube)
        if in_contact(ee, cube, d, grow=self.grow):
            # Slow down over the last centimetres so the cube does not coast past.
            vmax = self.v_push * float(np.clip(dist / 0.06, 0.35, 1.0))
            desired = cube - d * (CONTACT + self.grow) + d * min(vmax * dt * 1.5, dist)
        else:
            desired = approach_point(ee, cube, d, self.v_free * dt, self.orbit + self.grow, self.grow)
            vmax = self.v_free
        # Velocity- and acceleration-limited following of the desired point.
        want = desired - self.cmd
        n = float(np.linalg.norm(want))
        want_vel = want / dt if n <= vmax * dt else want / n * vmax
        dv = want_vel - self.vel
        dvn = float(np.linalg.norm(dv))
        if dvn > self.a_max * dt:
            dv *= self.a_max * dt / dvn
        self.vel = self.vel + dv
        self.cmd = self.cmd + self.vel * dt
        lag = self.cmd - ee
        if np.linalg.norm(lag) > 0.02:     # never run far ahead of a blocked arm
            self.cmd = ee + unit(lag) * 0.02
        return self.cmd.copy()
