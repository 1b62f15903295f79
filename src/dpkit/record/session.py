"""What every push-cube recording shares, scripted or teleoperated: the store it
appends to, the step it logs and the session note it leaves.

Both :mod:`dpkit.record.recorder` and :mod:`dpkit.record.teleop` build on this module;
it imports neither. The store's layout is described in docs/store-schema.md.
"""

from __future__ import annotations

import os

import numpy as np

from dpkit.config import DpkitError, from_dict, save_config, to_dict
from dpkit.data.store import EpisodeStore
from dpkit.envs.config import PushCubeConfig
from dpkit.envs.vary import describe as describe_vary

# Codes of the per-episode ``strategy`` meta (the store keeps them as ``strategy_names``).
STRATEGIES = ("direct", "forward_sideways", "sideways_forward", "teleop")


def open_or_create(path: str, env: PushCubeConfig) -> EpisodeStore:
    """The store at ``path`` to append to, created when it does not exist; an existing
    store must have been recorded with the same env config. The store comes back holding
    its write lock (a second recorder is refused in one line); ``store.close()`` releases it."""
    attrs = {"env_config": to_dict(env), "action_mode": env.action_mode,
             "strategy_names": list(STRATEGIES), "attempts": 0, "recordings": [],
             "vary": describe_vary(env.vary)}
    if not os.path.exists(path):
        try:
            return EpisodeStore.create(path, attrs, lock=True)
        except DpkitError:
            if not os.path.exists(path):
                raise           # not a race with another creator: a real error
    store = EpisodeStore.open(path, mode="a")
    try:
        old = store.attrs.get("env_config", {})
        try:                    # a store from before a field existed holds that field's default
            old = to_dict(from_dict(PushCubeConfig, old))
        except DpkitError:
            pass
        if old != to_dict(env):
            diff = sorted(k for k in set(old) | set(to_dict(env)) if old.get(k) != to_dict(env).get(k))
            raise DpkitError(f"cannot append to {path}: its env config differs in {', '.join(diff)}")
    except BaseException:
        store.close()
        raise
    return store


def next_attempt(store: EpisodeStore) -> int:
    """The attempt index a new recording starts at: after the last attempt the store
    counted (``attempts``, written when a session ends) and after the largest
    ``meta/attempt`` it holds (written with every episode, so it survives kill -9 and
    SIGTERM): episode seeds never repeat."""
    start = int(store.attrs.get("attempts", 0) or 0)
    if store.n_episodes and "attempt" in store.meta_keys:
        start = max(start, int(np.max(store.meta("attempt"))) + 1)
    return start


def record_step(env, obs: dict, target: np.ndarray, steps: dict[str, list]):
    """Command EE target ``target``, log the step (observation, action in the env's
    mode, the absolute target) into ``steps``; returns what ``env.step`` returns."""
    action = env.ee_target_to_action(target)
    for key, value in obs.items():
        steps.setdefault(key, []).append(value)
    steps.setdefault("action", []).append(np.asarray(action, dtype=np.float32))
    steps.setdefault("ee_target", []).append(np.asarray(target, dtype=np.float32))
    return env.step(action)


def log_session(store: EpisodeStore, cfg, first_attempt: int, attempts: int, session: dict) -> None:
    """Count a session's attempts in the store, add ``session`` to its ``recordings``
    and save the resolved config ``cfg`` as ``record_config.yaml`` beside the data."""
    recordings = list(store.attrs.get("recordings", [])) + [session]
    store.update_attrs(attempts=first_attempt + attempts, recordings=recordings)
    save_config(cfg, os.path.join(cfg.out, "record_config.yaml"))
