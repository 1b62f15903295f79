"""Simulated tasks: the push-cube task and its time-critical variant (Gymnasium).

Importing this package registers the Gymnasium ids; pybullet itself is only
imported when an env is made.
"""

from __future__ import annotations

import gymnasium as gym

from dpkit.envs.config import PushCubeConfig, time_critical_config

PUSH_ID = "dpkit/PushCube-v0"
TIME_CRITICAL_ID = "dpkit/PushCubeTimeCritical-v0"


def make_time_critical(**kwargs):
    from dpkit.envs.push_cube import PushCubeEnv
    config = kwargs.pop("config", None) or time_critical_config()
    return PushCubeEnv(config=config, **kwargs)


def register() -> None:
    if PUSH_ID not in gym.registry:
        gym.register(PUSH_ID, entry_point="dpkit.envs.push_cube:PushCubeEnv")
    if TIME_CRITICAL_ID not in gym.registry:
        gym.register(TIME_CRITICAL_ID, entry_point="dpkit.envs:make_time_critical")


def __getattr__(name):
    if name == "PushCubeEnv":
        from dpkit.envs.push_cube import PushCubeEnv
        return PushCubeEnv
    raise AttributeError(name)


register()

__all__ = ["PushCubeConfig", "PushCubeEnv", "time_critical_config", "PUSH_ID", "TIME_CRITICAL_ID"]
