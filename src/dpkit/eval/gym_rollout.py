"""Closed-loop rollouts in any Gymnasium env (the evaluator's generic path).

``make_envs`` builds a group's envs from the config the evaluator passes to its
workers (a push-cube config or a :class:`~dpkit.envs.generic.GymConfig`, as a
dict) and returns the matching group runner, so the evaluator's scheduling,
resume and crash handling are the same for every env. ``run_gym_group`` mirrors
:func:`dpkit.eval.rollout.run_group` without the push-cube specifics (cube
tracks, charged latency).
"""

from __future__ import annotations

import time

import numpy as np

from dpkit.config import DpkitError, from_dict, to_dict
from dpkit.envs.generic import GymConfig, GymEnv


def is_gym(env_dict: dict) -> bool:
    return bool(env_dict.get("env_id"))


def make_envs(env_dict: dict, n: int):
    """(envs, group runner) for ``n`` episodes side by side."""
    if is_gym(env_dict):
        cfg = from_dict(GymConfig, env_dict)
        return [GymEnv(cfg) for _ in range(n)], run_gym_group
    from dpkit.envs.config import PushCubeConfig
    from dpkit.envs.push_cube import PushCubeEnv
    from dpkit.eval.rollout import run_group
    cfg = from_dict(PushCubeConfig, env_dict)
    return [PushCubeEnv(cfg) for _ in range(n)], run_group


def _merge(recorded: dict, given, default) -> dict:
    """``recorded`` values, replaced by every value of ``given`` that differs from ``default``."""
    out = dict(recorded)
    for key, value in to_dict(given).items():
        base = to_dict(default)[key]
        if isinstance(value, dict) and isinstance(base, dict) and key in ("action", "success"):
            out[key] = {**(out.get(key) or {}), **{k: v for k, v in value.items() if v != base.get(k)}}
        elif value != base:
            out[key] = value
    return out


def wants_gym(given: GymConfig, meta: dict) -> bool:
    """Whether a checkpoint is evaluated in a gymnasium env rather than the push-cube task:
    asked for, recorded in one, or trained on named store keys (not a push-cube recording)."""
    pc = meta.get("policy_config") or {}
    return bool(given.env_id or meta.get("gym") or pc.get("lowdim_inputs") or pc.get("image_inputs"))


def gym_config_for(given: GymConfig, meta: dict) -> GymConfig:
    """The env of an evaluation: what the checkpoint's data was recorded in (``meta["gym"]``),
    overridden by what the evaluation config sets; checked against the policy's inputs."""
    cfg = from_dict(GymConfig, _merge(meta.get("gym") or {}, given, GymConfig()))
    if not cfg.env_id:
        raise DpkitError("this policy was not trained on a push-cube or gymnasium recording; "
                         "evaluate it with --env-id ID [--env-module M] (docs/generic-envs.md)")
    policy_cfg = meta.get("policy_config", {})
    from dpkit.policy.config import PolicyConfig
    pcfg = from_dict(PolicyConfig, policy_cfg)
    env = GymEnv(cfg)
    try:
        obs, _ = env.reset(seed=0)
        missing = [k for k in pcfg.obs_keys if k not in obs]
        if missing:
            raise DpkitError(f"env '{cfg.env_id}' gives no '{missing[0]}' for the policy (mapped obs: "
                             f"{', '.join(obs) or '(none)'}; map it with --gym.obs.{missing[0]} SOURCE)")
        for key in pcfg.lowdim_keys:
            want = len(meta.get("normalizer", {}).get(key, {}).get("min", [])) or None
            if want and obs[key].shape[-1] != want:
                raise DpkitError(f"policy input '{key}' has {want} values, env '{cfg.env_id}' gives "
                                 f"{obs[key].shape[-1]}")
        if int(meta.get("action_dim", env.action_dim)) != env.action_dim:
            raise DpkitError(f"policy acts with {meta.get('action_dim')} values, env '{cfg.env_id}' takes "
                             f"{env.action_dim}")
    finally:
        env.close()
    return cfg


def _stack(obs_list: list[dict]) -> dict[str, np.ndarray | None]:
    keys = set().union(*obs_list)
    return {k: np.stack([o[k] for o in obs_list]) if all(k in o for o in obs_list) else None for k in keys}


def run_gym_group(policy, envs: list[GymEnv], episodes: list[tuple[int, int]], steps: int | None = None,
                  keep_trajectory: bool = True):
    """Run ``episodes`` [(index, seed), ...] in ``envs``; yield one result per finished episode."""
    n = len(episodes)
    assert len(envs) >= n
    policy.reset(n_envs=n, seeds=[s for _, s in episodes])
    obs, calls, t0, ret, succ = [None] * n, [[] for _ in range(n)], [0.0] * n, [0.0] * n, [False] * n
    for slot, (idx, seed) in enumerate(episodes):
        envs[slot].render_frames = True
        obs[slot], _ = envs[slot].reset(seed=seed)
        policy.reset_env(slot, seed)
        t0[slot] = time.perf_counter()
    active = list(range(n))
    while active:
        actions = policy.act(_stack([obs[i] for i in active]), active=active, steps=steps)
        for call in policy.last_calls:
            for i, row in zip(call["envs"], call["rows"]):
                calls[i].append({"latency_s": call["latency_s"], "batch": call["batch"], **row})
        finished = []
        for row, i in enumerate(active):
            env = envs[i]
            env.render_frames = policy.frames_needed(i)
            obs[i], reward, terminated, truncated, info = env.step(actions[row])
            ret[i] += reward
            succ[i] = succ[i] or info["is_success"]
            if not (terminated or truncated):
                continue
            finished.append(i)
            fps = env.fps
            result = {"episode": episodes[i][0], "seed": episodes[i][1], "success": bool(succ[i]),
                      "steps": int(env.steps), "sim_time": env.steps / fps if fps else 0.0,
                      "wall_time": time.perf_counter() - t0[i], "final_dist": float("nan"),
                      "cube_path": 0.0, "ee_path": 0.0, "return": float(ret[i]),
                      "calls": len(calls[i]), "latencies_ms": [c["latency_s"] * 1000 for c in calls[i]],
                      "nfe": int(sum(c.get("nfe", 0) for c in calls[i])),
                      "batch": [c.get("batch", 1) for c in calls[i]], "crashed": False}
            yield result
        active = [i for i in active if i not in finished]
