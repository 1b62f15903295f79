"""The second store of the peer comparison (issue 33): Gymnasium's continuous Lunar Lander
(``LunarLanderContinuous-v3``, Box2D: ``pip install "gymnasium[box2d]"``; no test uses it),
recorded with ``dpkit record-gym`` from Gymnasium's own scripted ``heuristic`` controller.

Importing this module registers ``DpkitPeer/LunarLanderContinuous-v3``: the same env with
``info["is_success"]`` at the end of an episode, true when the lander came to rest on the ground
and the episode's return is at least 200 (Gymnasium's own "solved" mark for an episode); a
crash, a flight off the screen or a low-scoring landing is a failure. Observation: x, y,
vx, vy, angle, angular velocity (the lander) and the two leg contacts; action: main and side
engine in [-1, 1]. With ``benchmarks/peer`` on ``PYTHONPATH``::

    dpkit record-gym --env-id DpkitPeer/LunarLanderContinuous-v3 --env-module lunar_lander \\
        --expert lunar_lander:expert --episodes 100 --seed 0 \\
        --gym.obs.lander "[0:6]" --gym.obs.legs "[6:8]" --out lander.zarr
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

ENV_ID = "DpkitPeer/LunarLanderContinuous-v3"
SOLVED = 200.0


class Landed(gym.Wrapper):
    """``info["is_success"]``: at rest on the ground, with a return of at least ``SOLVED``."""

    def reset(self, **kwargs):
        self._return = 0.0
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._return += float(reward)
        at_rest = terminated and not self.env.unwrapped.lander.awake
        info["is_success"] = bool(at_rest and self._return >= SOLVED)
        return obs, reward, terminated, truncated, info


def make(**kwargs):
    return Landed(gym.make("LunarLander-v3", continuous=True, **kwargs))


if ENV_ID not in gym.registry:
    gym.register(ENV_ID, entry_point=make, max_episode_steps=1000)


def expert(obs, env) -> np.ndarray:
    """Gymnasium's scripted lander (``gymnasium.envs.box2d.lunar_lander.heuristic``)."""
    from gymnasium.envs.box2d.lunar_lander import heuristic
    return np.asarray(heuristic(env.unwrapped, np.asarray(obs, np.float64)), np.float32)
