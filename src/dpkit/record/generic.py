"""Record demonstrations in any Gymnasium env (``dpkit record-gym``).

The expert is named, never written as code: ``module:callable`` names a function
(or a module-level callable object) ``expert(obs, env) -> action`` that gets the
env's raw observation and the Gymnasium env, and returns an action in the env's
units; an object with a ``reset(seed)`` method is reset at every episode. The
built-ins ``zero`` and ``random`` (uniform over the action space) give baselines.

Each step stores the mapped observation (the store keys of ``gym.obs``), the
action in policy units (the inverse of ``gym.action``), and the reward. The store
declares its keys (``observation_keys``, ``action_key``) and carries the env
config under ``gym``, so ``dpkit train`` and ``dpkit eval`` need nothing more.
"""

from __future__ import annotations

import importlib
import time
from dataclasses import dataclass, field

import numpy as np

from dpkit.config import DpkitError, check_seed, save_config, to_dict
from dpkit.data.store import EpisodeStore
from dpkit.envs.generic import GymConfig, GymEnv
from dpkit.stats import wilson_interval
from dpkit.seeding import episode_seed

BUILTIN = ("zero", "random")


@dataclass
class GymRecordConfig:
    """Record episodes of a scripted expert in a Gymnasium env into a zarr store."""

    out: str = ""
    expert: str = ""              # module:callable | zero | random
    episodes: int = 10            # attempts
    seed: int = 0
    keep_failed: bool = False
    progress: bool = True
    gym: GymConfig = field(default_factory=GymConfig)

    def validate(self) -> None:
        if not self.out:
            raise DpkitError("record-gym needs --out DATA.zarr")
        if not self.gym.env_id:
            raise DpkitError("record-gym needs --env-id ID")
        if not self.expert:
            raise DpkitError("record-gym needs --expert module:callable (or zero, random)")
        if self.expert not in BUILTIN and ":" not in self.expert:
            raise DpkitError(f"expert '{self.expert}' is not module:callable, zero or random")
        if self.episodes < 1:
            raise DpkitError("--episodes must be at least 1")
        check_seed(self.seed, "--seed")


def load_expert(name: str):
    """The callable named ``module:attr`` (``attr`` may be dotted)."""
    if name == "zero":
        return lambda obs, env: np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
    if name == "random":
        return lambda obs, env: env.action_space.sample()
    module, _, attr = name.partition(":")
    try:
        obj = importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name and (module == exc.name or module.startswith(exc.name + ".")):
            raise DpkitError(f"cannot import expert module '{module}' (is it on PYTHONPATH?)") from None
        raise
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise DpkitError(f"expert '{name}': module '{module}' has no '{attr}'")
        obj = getattr(obj, part)
    if not callable(obj):
        raise DpkitError(f"expert '{name}' is not callable")
    return obj


def _open_or_create(cfg: GymRecordConfig, env: GymEnv) -> EpisodeStore:
    images = env.image_keys()
    attrs = {"gym": to_dict(env.cfg) | {"obs": env.obs_map},
             "observation_keys": {"lowdim": [k for k in env.obs_map if k not in images], "image": images},
             "action_key": "action", "fps": env.fps or None}
    path = cfg.out
    from pathlib import Path
    if not Path(path).exists():
        try:
            return EpisodeStore.create(path, attrs, lock=True)     # holds the write lock
        except DpkitError:
            if not Path(path).exists():
                raise
    store = EpisodeStore.open(path, mode="a")                       # holds the write lock
    old = store.attrs.get("gym", {})
    if old.get("env_id") != cfg.gym.env_id or old.get("obs") != env.obs_map:
        store.close()
        raise DpkitError(f"store {path} was recorded in '{old.get('env_id')}' with obs {old.get('obs')}; "
                         f"use another --out")
    return store


def run_episode(env: GymEnv, expert, seed: int) -> tuple[dict[str, np.ndarray], dict]:
    """One episode of ``expert``: (arrays of the store's keys, facts)."""
    obs, _ = env.reset(seed=seed)
    if hasattr(expert, "reset"):
        expert.reset(seed)
    steps: dict[str, list] = {}
    success, ret = False, 0.0
    while True:
        env_action = np.asarray(expert(env.last_raw, env.env), dtype=np.float64)
        for key, value in obs.items():
            steps.setdefault(key, []).append(value)
        steps.setdefault("action", []).append(env.to_policy_action(env_action))
        obs, reward, terminated, truncated, info = env.step(env_action, env_units=True)
        steps.setdefault("reward", []).append(np.float32(reward))
        ret += reward
        success = success or info["is_success"]
        if terminated or truncated:
            break
    arrays = {k: np.stack(v) for k, v in steps.items()}
    return arrays, {"success": success, "return": ret, "steps": env.steps}


def record_gym(cfg: GymRecordConfig) -> dict:
    cfg.validate()
    env = GymEnv(cfg.gym)
    expert = load_expert(cfg.expert)
    try:
        store = _open_or_create(cfg, env)
    except BaseException:
        env.close()
        raise
    try:
        return _record_gym_into(store, cfg, env, expert)
    finally:
        store.close()


def _record_gym_into(store: EpisodeStore, cfg: GymRecordConfig, env: GymEnv, expert) -> dict:
    from tqdm import tqdm

    from dpkit.record.session import next_attempt
    start = next_attempt(store)
    t0 = time.perf_counter()
    successes, kept = 0, 0
    try:
        for i in tqdm(range(cfg.episodes), desc="record", unit="ep", disable=not cfg.progress):
            seed = episode_seed(cfg.seed, start + i)
            arrays, facts = run_episode(env, expert, seed)
            successes += facts["success"]
            if facts["success"] or cfg.keep_failed:
                store.append_episode(arrays, {"seed": int(seed), "attempt": start + i,
                                              "success": int(facts["success"]),
                                              "steps": int(facts["steps"]), "return": float(facts["return"])})
                kept += 1
    finally:
        env.close()
    session = {"expert": cfg.expert, "seed": cfg.seed, "attempts": cfg.episodes, "successes": successes,
               "kept": kept}
    store.update_attrs(attempts=start + cfg.episodes,
                       recordings=list(store.attrs.get("recordings", [])) + [session])
    save_config(cfg, store.path / "record_config.yaml")
    lo, hi = wilson_interval(successes, cfg.episodes)
    return {"store": str(store.path), "attempts": cfg.episodes, "successes": successes, "kept": kept,
            "success_rate": successes / cfg.episodes, "ci95": [lo, hi], "seconds": time.perf_counter() - t0,
            "episodes_in_store": store.n_episodes, "steps_in_store": store.n_steps}
