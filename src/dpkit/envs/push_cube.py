"""Push a cube to a target with a Franka Panda (PyBullet, DIRECT mode).

Gymnasium API. Observations are a dict: the low-dimensional keys ``ee_pos`` (EE x, y),
``cube_pose`` (x, y, yaw folded into [-pi/4, pi/4) by the cube's symmetry) and
``joints`` (7 arm angles) are always present; ``rgb``, ``seg`` and ``wrist`` images
(uint8, HxWx3) are added when the config's ``obs`` asks for them.

Two things go beyond the plain Gymnasium contract, both for closed-loop control:

* ``render_frames``: set it to False and the next observations carry no images.
  A policy with observation horizon 2 that executes 8 actions needs frames for
  only 2 of every 8 steps, and a 96x96 frame costs about 18 ms on a CPU.
* ``advance(seconds)``: the world goes on for ``seconds`` while the robot holds its
  last command. The time-critical runner charges each policy call's latency this
  way, so a slow policy loses simulated time (docs/design.md, the task).

With ``cfg.vary`` set, every reset draws the episode's variation (cube size, colours,
light, camera, distractor; :mod:`dpkit.envs.vary`) from its seed: ``env.cfg`` is then
the episode's config, ``env.base_cfg`` the one the env was made with, and
``env.variation`` the drawn values.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from dpkit.envs._bullet import connect, p
from dpkit.envs.config import PushCubeConfig
from dpkit.envs.robot import LOWER, REST, UPPER, Panda
from dpkit.envs.scene import Cameras, build_scene


def fold_yaw(yaw: float) -> float:
    """Cube yaw modulo its 90° symmetry, in [-pi/4, pi/4)."""
    q = math.pi / 2
    return (yaw + q / 2) % q - q / 2


class PushCubeEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(self, config: PushCubeConfig | None = None, render_mode: str | None = "rgb_array",
                 gui: bool = False, **overrides):
        cfg = config or PushCubeConfig()
        if overrides:
            from dataclasses import replace
            cfg = replace(cfg, **overrides)
        cfg.validate()
        self.cfg = self.base_cfg = cfg
        self.variation: dict = {}
        self.render_mode = render_mode
        self.metadata = dict(self.metadata, render_fps=cfg.control_hz)
        self.c = connect(p.GUI if gui else None)
        self.robot = None
        self._build_world()
        ex, ey = cfg.ee_start
        self._q_start, _ = self.robot.ik.solve([ex, ey, cfg.ee_height], REST)
        self.render_frames = True
        self.speed_scale = 1.0
        self._build_spaces()
        self._steps = 0
        self._sim_time = 0.0
        self._success = False

    def _build_world(self) -> None:
        """Build the world from scratch. Done at every reset: pybullet's
        saveState/restoreState leaves solver caches behind that make an episode
        depend on the episodes before it (measured: ~1 in 20 episodes differed);
        a rebuild costs ~65 ms and makes every episode a function of its seed."""
        c, cfg = self.c, self.cfg
        c.resetSimulation()
        c.setGravity(0, 0, -9.81)
        c.setTimeStep(1.0 / cfg.physics_hz)
        c.setPhysicsEngineParameter(deterministicOverlappingPairs=1)
        self.bodies = build_scene(c, cfg)
        if self.robot is None:
            self.robot = Panda(c)
        else:
            self.robot.load()
        self.cameras = Cameras(c, cfg, self.bodies, self.robot.uid)

    # ------------------------------------------------------------------ spaces
    def _build_spaces(self) -> None:
        cfg = self.cfg
        inf = np.float32(np.inf)
        obs = {
            "ee_pos": spaces.Box(-inf, inf, (2,), np.float32),
            "cube_pose": spaces.Box(-inf, inf, (3,), np.float32),
            "joints": spaces.Box(LOWER.astype(np.float32), UPPER.astype(np.float32), dtype=np.float32),
        }
        for key in cfg.image_keys:
            obs[key] = spaces.Box(0, 255, (cfg.image_size, cfg.image_size, 3), np.uint8)
        self.observation_space = spaces.Dict(obs)
        if cfg.action_mode == "joints":
            self.action_space = spaces.Box(LOWER.astype(np.float32), UPPER.astype(np.float32),
                                           dtype=np.float32)
        elif cfg.action_mode == "ee_abs":
            lo = np.array([cfg.workspace_x[0], cfg.workspace_y[0]], np.float32)
            hi = np.array([cfg.workspace_x[1], cfg.workspace_y[1]], np.float32)
            self.action_space = spaces.Box(lo, hi, dtype=np.float32)
        else:
            s = np.float32(cfg.max_ee_step)
            self.action_space = spaces.Box(-s, s, (2,), np.float32)

    # ------------------------------------------------------------------ state
    def cube_pose(self) -> np.ndarray:
        pos, orn = self.c.getBasePositionAndOrientation(self.bodies["cube"])
        yaw = self.c.getEulerFromQuaternion(orn)[2]
        return np.array([pos[0], pos[1], fold_yaw(yaw)])

    def ee_xy(self) -> np.ndarray:
        return self.robot.ee_pos()[:2]

    def cube_distance(self) -> float:
        return float(np.linalg.norm(self.cube_pose()[:2] - np.asarray(self.cfg.target)))

    @property
    def sim_time(self) -> float:
        return self._sim_time

    @property
    def steps(self) -> int:
        return self._steps

    # ------------------------------------------------------------------ api
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._draw_variation(seed)
        cfg = self.cfg
        c = self.c
        self._build_world()
        self.robot.reset(self._q_start)
        options = options or {}
        if "cube_xy" in options:
            cx, cy = map(float, options["cube_xy"])
        else:
            cx = float(self.np_random.uniform(*cfg.start_x))
            cy = float(self.np_random.uniform(*cfg.start_y))
        yaw = float(options.get("cube_yaw", self.np_random.uniform(-math.pi / 4, math.pi / 4)))
        c.resetBasePositionAndOrientation(self.bodies["cube"], [cx, cy, cfg.cube_size / 2],
                                          c.getQuaternionFromEuler([0, 0, yaw]))
        c.resetBaseVelocity(self.bodies["cube"], [0, 0, 0], [0, 0, 0])
        self._steps = 0
        self._sim_time = 0.0
        self._success = False
        self.speed_scale = 1.0
        self.render_frames = True
        return self._observe(), self._info()

    def _draw_variation(self, seed: int | None) -> None:
        base = self.base_cfg
        if not base.vary:
            return
        from dataclasses import replace

        from dpkit.envs.vary import draw
        if seed is None:        # unseeded reset: a variation seed from the env's own stream
            seed = int(self.np_random.integers(2 ** 32))
        self.variation = draw(base.vary, seed, base)
        self.cfg = replace(base, **self.variation)

    def step(self, action):
        cfg = self.cfg
        action = np.asarray(action, dtype=np.float64).reshape(-1)
        if action.shape[0] != cfg.action_dim or not np.all(np.isfinite(action)):
            raise ValueError(f"action must be {cfg.action_dim} finite numbers, got {action!r}")
        self.robot.command(self._joint_target(action))
        self._simulate(cfg.substeps)
        self._steps += 1
        return self._finish_step()

    def advance(self, seconds: float) -> bool:
        """Let ``seconds`` of simulated time pass with the robot holding its command.

        Returns True when the episode is over afterwards (success or time limit).
        """
        n = int(round(max(0.0, seconds) * self.cfg.physics_hz))
        if n:
            self._simulate(n)
        self._check_success()
        return self._success or self._time_up()

    def render(self):
        size = self.cfg.render_size
        return self.cameras.scene(True, False, size=size)["rgb"]

    def close(self):
        try:
            self.robot.close()
            self.c.disconnect()
        except p.error:
            pass

    # ------------------------------------------------------------------ helpers
    def ee_target_to_action(self, target_xy) -> np.ndarray:
        """The action, in this env's action mode, that commands EE target ``target_xy``."""
        target = self._clip_target(np.asarray(target_xy, dtype=np.float64))
        mode = self.cfg.action_mode
        if mode == "ee_abs":
            return target
        if mode == "ee_rel":
            return target - self.ee_xy()
        q, _ = self.robot.ik.solve([target[0], target[1], self.cfg.ee_height], self.robot.joints())
        return q

    @property
    def step_limit(self) -> float:
        """The largest EE move of one step (m): ``max_ee_step`` scaled by the speed."""
        return self.cfg.max_ee_step * self.speed_scale

    def _clip_target(self, target: np.ndarray) -> np.ndarray:
        cfg = self.cfg
        ee = self.ee_xy()
        delta = target - ee
        limit = self.step_limit
        norm = float(np.linalg.norm(delta))
        if norm > limit:
            delta *= limit / norm
        out = ee + delta
        out[0] = np.clip(out[0], *cfg.workspace_x)
        out[1] = np.clip(out[1], *cfg.workspace_y)
        return out

    def _joint_target(self, action: np.ndarray) -> np.ndarray:
        mode = self.cfg.action_mode
        if mode == "joints":
            q = np.clip(action, LOWER, UPPER)
            if self.speed_scale < 1.0:
                now = self.robot.joints()
                q = now + self.speed_scale * (q - now)
            return q
        target = action if mode == "ee_abs" else self.ee_xy() + action
        target = self._clip_target(target)
        q, _ = self.robot.ik.solve([target[0], target[1], self.cfg.ee_height], self.robot.joints())
        return q

    def _simulate(self, substeps: int) -> None:
        for _ in range(substeps):
            self.c.stepSimulation()
        self._sim_time += substeps / self.cfg.physics_hz

    def _check_success(self) -> None:
        if self.cube_distance() <= self.cfg.success_radius:
            self._success = True

    def _time_up(self) -> bool:
        limit = self.cfg.time_limit_s
        return limit is not None and self._sim_time >= limit - 1e-9

    def _finish_step(self):
        self._check_success()
        terminated = self._success
        truncated = (not terminated) and (self._steps >= self.cfg.max_steps or self._time_up())
        reward = 1.0 if terminated else 0.0
        return self._observe(), reward, terminated, truncated, self._info()

    def _info(self) -> dict:
        return {"is_success": self._success, "cube_dist": self.cube_distance(),
                "sim_time": self._sim_time, "steps": self._steps}

    def _observe(self) -> dict[str, np.ndarray]:
        obs = {
            "ee_pos": self.ee_xy().astype(np.float32),
            "cube_pose": self.cube_pose().astype(np.float32),
            "joints": self.robot.joints().astype(np.float32),
        }
        keys = self.cfg.image_keys
        if keys and self.render_frames:
            if "rgb" in keys or "seg" in keys:
                obs.update(self.cameras.scene("rgb" in keys, "seg" in keys))
            if "wrist" in keys:
                obs["wrist"] = self.cameras.wrist(*self.robot.hand_pose())
        return obs
