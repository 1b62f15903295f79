"""The ``grid`` scripted expert: slider-like input (the seed's dataset 1).

The EE target moves along one axis at a time, in uneven jumps with pauses, and
overshoots a coordinate before coming back, as a person dragging one debug slider
after the other does. Each push is axis-aligned: line up behind the cube on one
axis, push along it, and when the cube has drifted, back off and line up again.
The strategy decides which axis is pushed first (``forward_sideways``: x first;
``sideways_forward``: y first); afterwards the axis with the larger error is
corrected until the cube is on the target.
"""

from __future__ import annotations

import numpy as np

from dpkit.envs.config import PushCubeConfig
from dpkit.record.geometry import CONTACT, SAFE, STANDOFF, size_offset

ALIGN_TOL = 0.015      # lateral misalignment that makes the operator line up again
DONE_TOL = 0.007       # an axis counts as done when the cube is this close
EDGE_Y, EDGE_X = 0.37, 0.67


class GridExpert:
    name = "grid"

    def __init__(self, cfg: PushCubeConfig, rng: np.random.Generator,
                 p_pause: float = 0.15, p_overshoot: float = 0.45):
        self.cfg = cfg
        self.rng = rng
        self.p_pause = p_pause
        self.p_overshoot = p_overshoot
        grow = size_offset(cfg.cube_size)
        self.contact, self.safe = CONTACT + grow, SAFE + grow

    def reset(self, obs: dict) -> None:
        c0 = np.asarray(obs["cube_pose"][:2], dtype=np.float64)
        t = np.asarray(self.cfg.target, dtype=np.float64)
        if abs(c0[1] - t[1]) < 0.04:
            self.strategy = "direct"
            self.order = [0]
        elif self.rng.random() < 0.5:
            self.strategy = "forward_sideways"
            self.order = [0, 1]
        else:
            self.strategy = "sideways_forward"
            self.order = [1, 0]
        self.events: list[str] = []
        self.cmd = np.asarray(obs["ee_pos"], dtype=np.float64).copy()
        self.task = None            # (axis, sign, goal coordinate)
        self.route: list[tuple[int, float]] = []
        self.overshoot: float | None = None
        self.max_jump = self.rng.uniform(0.018, 0.028)

    # -------------------------------------------------------------- planning
    def _next_task(self, cube: np.ndarray):
        t = np.asarray(self.cfg.target, dtype=np.float64)
        err = t - cube
        while self.order:
            axis = self.order.pop(0)
            if abs(err[axis]) > DONE_TOL:
                break
        else:
            axis = int(np.argmax(np.abs(err)))
            if abs(err[axis]) <= DONE_TOL:
                axis = 0 if abs(err[0]) >= abs(err[1]) else 1
        sign = 1.0 if err[axis] >= 0 else -1.0
        return axis, sign, float(t[axis])

    def _edge_task(self, cube: np.ndarray):
        """Bring a cube that drifted towards the workspace edge back first: beyond
        it, there is no room left for the EE to get behind the cube."""
        t = np.asarray(self.cfg.target, dtype=np.float64)
        if abs(cube[1]) > EDGE_Y:
            return 1, -float(np.sign(cube[1])), float(t[1])
        if cube[0] > EDGE_X:
            return 0, -1.0, float(t[0])
        return None

    def _plan_route(self, ee: np.ndarray, cube: np.ndarray, axis: int, sign: float) -> None:
        """Axis-aligned waypoints to the point behind the cube, never through it."""
        other = 1 - axis
        behind = cube[axis] - sign * (self.contact + STANDOFF)
        band = self.safe + 0.006
        route = []
        beside = abs(ee[other] - cube[other]) < band
        not_behind = sign * (ee[axis] - cube[axis]) > -(self.contact - 0.004)
        if beside and not_behind:
            side = np.sign(ee[other] - cube[other]) or self.rng.choice([-1.0, 1.0])
            route.append((other, float(cube[other] + side * band)))
        route.append((axis, float(behind)))
        route.append((other, float(cube[other])))
        lo = (self.cfg.workspace_x, self.cfg.workspace_y)
        self.route = [(a, float(np.clip(v, *lo[a]))) for a, v in route]

    # -------------------------------------------------------------- motion
    def _slider_move(self, axis: int, goal: float) -> bool:
        """Move the commanded target along one axis in a jerky step; True when there."""
        if self.rng.random() < self.p_pause:
            return False
        rest = goal - self.cmd[axis]
        if abs(rest) < 0.002:
            if self.overshoot is not None:
                self.overshoot = None
            return True
        jump = self.rng.uniform(0.006, self.max_jump)
        if abs(rest) <= jump:
            if self.overshoot is None and self.rng.random() < self.p_overshoot:
                self.overshoot = np.sign(rest) * self.rng.uniform(0.006, 0.018)
                self.cmd[axis] = goal + self.overshoot
                return False
            self.cmd[axis] = goal
            return False
        self.cmd[axis] += np.sign(rest) * jump
        return False

    def act(self, obs: dict) -> np.ndarray:
        ee = np.asarray(obs["ee_pos"], dtype=np.float64)
        cube = np.asarray(obs["cube_pose"][:2], dtype=np.float64)
        guard = self._edge_task(cube)
        if guard is not None and (self.task is None or self.task[0] != guard[0]):
            self.task = guard
            self.events.append("edge")
            self._plan_route(ee, cube, guard[0], guard[1])
        if self.task is None:
            self.task = self._next_task(cube)
            self._plan_route(ee, cube, self.task[0], self.task[1])
        axis, sign, goal = self.task
        other = 1 - axis
        if self.route:
            a, v = self.route[0]
            if self._slider_move(a, v):
                self.route.pop(0)
            return self.cmd.copy()
        # Pushing along the axis.
        remaining = sign * (goal - cube[axis])
        if remaining < DONE_TOL:
            self.task = None
            return self.cmd.copy()
        misaligned = abs(ee[other] - cube[other]) > ALIGN_TOL
        lost = sign * (ee[axis] - cube[axis]) > -(self.contact - 0.006) or \
            sign * (cube[axis] - ee[axis]) > self.contact + STANDOFF + 0.03
        if misaligned or lost:
            self._plan_route(ee, cube, axis, sign)
            return self.cmd.copy()
        if self.rng.random() < self.p_pause:
            return self.cmd.copy()
        self.cmd[other] = ee[other]
        step = min(self.rng.uniform(0.006, 0.014), remaining + 0.004)
        self.cmd[axis] = ee[axis] + sign * step
        return self.cmd.copy()
