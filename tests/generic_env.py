"""A toy Gymnasium task that is not dpkit's: move a point to a goal on a 2-D plane.

Importing this module registers two ids (``--env-module generic_env`` with
``tests`` on PYTHONPATH):

* ``DpkitTest/PointReach-v0``: Dict observation {"pos": (2,), "goal": (2,)}
* ``DpkitTest/PointReachBox-v0``: the same as a flat Box (pos x, pos y, goal x, goal y)

Action: a velocity in [-1, 1]^2, the point moves ``0.1 * action`` per step. Success
(``info["is_success"]``, which also terminates): within ``tolerance`` (0.1) of the
goal; 50 steps at most. ``render()`` draws a 32x32 picture (goal green, point red).
``expert`` is the scripted demonstrator for ``--expert generic_env:expert``.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

STEP = 0.1


class PointReach(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, render_mode: str | None = None, flat: bool = False, tolerance: float = 0.1):
        self.render_mode = render_mode
        self.flat = flat
        self.tolerance = tolerance
        box = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.observation_space = (spaces.Box(-1.0, 1.0, (4,), np.float32) if flat
                                  else spaces.Dict({"pos": box, "goal": box}))
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.pos = np.zeros(2)
        self.goal = np.zeros(2)

    def _obs(self):
        pos, goal = self.pos.astype(np.float32), self.goal.astype(np.float32)
        return np.concatenate([pos, goal]) if self.flat else {"pos": pos, "goal": goal}

    def _dist(self) -> float:
        return float(np.linalg.norm(self.goal - self.pos))

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        while True:
            self.pos = self.np_random.uniform(-0.8, 0.8, 2)
            self.goal = self.np_random.uniform(-0.8, 0.8, 2)
            if self._dist() > 0.4:
                break
        return self._obs(), {"distance": self._dist(), "is_success": False}

    def step(self, action):
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        self.pos = np.clip(self.pos + STEP * a, -1.0, 1.0)
        dist = self._dist()
        success = dist < self.tolerance
        return self._obs(), -dist, success, False, {"distance": dist, "is_success": success}

    def render(self):
        img = np.zeros((32, 32, 3), np.uint8)
        for xy, channel in ((self.goal, 1), (self.pos, 0)):
            r, c = ((np.asarray(xy) + 1.0) / 2.0 * 31).round().astype(int)
            img[max(0, r - 1):r + 2, max(0, c - 1):c + 2, channel] = 255
        return img


def expert(obs, env):
    """Head for the goal at full speed, slowing down over the last step's distance."""
    if isinstance(obs, dict):
        pos, goal = np.asarray(obs["pos"]), np.asarray(obs["goal"])
    else:
        pos, goal = np.asarray(obs[:2]), np.asarray(obs[2:4])
    d = goal - pos
    n = float(np.linalg.norm(d))
    if n < 1e-9:
        return np.zeros(2, np.float32)
    return (d / n * min(1.0, n / STEP)).astype(np.float32)


for _id, _kw in (("DpkitTest/PointReach-v0", {}), ("DpkitTest/PointReachBox-v0", {"flat": True})):
    if _id not in gym.registry:
        gym.register(_id, entry_point=PointReach, kwargs=_kw, max_episode_steps=50)
