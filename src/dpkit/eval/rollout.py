"""Closed-loop rollouts of a policy in a group of envs stepped in lockstep.

A *group* is a fixed list of episodes run side by side: one env per episode, one
batched policy call for all envs whose action queue is empty. Which episodes form
a group depends only on the evaluation config (never on the number of worker
processes), and every source of randomness is seeded by the episode, so results
are reproducible whatever runs them.

Time-critical envs charge each policy call's latency to the simulated clock:
``measured`` (wall time of the call that served the env), ``fixed``, or ``profile``
(a + b * NFE of the call on a named device, :mod:`dpkit.eval.latency`).
"""

from __future__ import annotations

import time

import numpy as np

from dpkit.envs.config import PushCubeConfig
from dpkit.eval.latency import charge, load_profile
from dpkit.policy.base import corrects_seam


def _stack(obs_list: list[dict]) -> dict[str, np.ndarray]:
    keys = obs_list[0].keys()
    return {k: np.stack([o[k] for o in obs_list]) if all(k in o for o in obs_list) else None for k in keys}


def _latency(cfg: PushCubeConfig, measured_s: float, call: dict, profile: dict | None) -> float:
    """Simulated seconds one policy call costs the env that it served."""
    if cfg.latency == "measured":
        return measured_s
    if cfg.latency == "fixed":
        return cfg.fixed_latency_s
    return charge(profile, int(call.get("nfe", call.get("steps", 1))), int(call.get("batch", 1)))


def run_group(policy, envs: list, episodes: list[tuple[int, int]], steps: int | None = None,
              keep_trajectory: bool = True, execution: str = "sync", reanchor: bool = True,
              seam_spread: bool = True, rtc_finish: str = "none", video=None):
    """Run ``episodes`` [(index, seed), ...] in ``envs`` (one each); yield one result dict
    per episode as it ends. ``video``: a frame hook (:class:`dpkit.eval.video.EpisodeVideos`)
    told of every step of the episodes it ``wants``; the others never see it. ``reanchor``:
    under async/rtc execution with relative EE actions, correct each chunk's seam
    (:mod:`dpkit.policy.base`), with ``seam_spread`` carrying what the env's step limit
    would clip over the next actions; ``rtc_finish``: what rtc does with the finished chunk
    (:class:`dpkit.policy.guidance.Guide`)."""
    n = len(episodes)
    assert len(envs) >= n
    cfg: PushCubeConfig = envs[0].cfg
    profile = load_profile(cfg.latency_profile) if cfg.latency == "profile" else None
    policy.execution, policy.control_dt = execution, 1.0 / cfg.control_hz
    policy.reanchor = corrects_seam(reanchor, execution, cfg.action_mode)
    policy.seam_limit = cfg.max_ee_step if policy.reanchor and seam_spread else None
    policy.rtc_finish = rtc_finish
    charge_of = None if cfg.latency == "none" else (lambda call: _latency(cfg, call["latency_s"], call, profile))
    policy.reset(n_envs=n, seeds=[s for _, s in episodes])
    obs, tracks, t0 = [None] * n, [None] * n, [0.0] * n
    filmed: set[int] = set()
    for slot, (idx, seed) in enumerate(episodes):
        o, _ = envs[slot].reset(seed=seed)
        policy.reset_env(slot, seed)
        obs[slot] = o
        t0[slot] = time.perf_counter()
        tracks[slot] = {"cube": [o["cube_pose"][:2].tolist()], "ee": [o["ee_pos"].tolist()],
                        "calls": [], "start": o["cube_pose"][:2].tolist(),
                        "start_yaw": float(o["cube_pose"][2])}
        if video is not None and video.wants(idx):
            filmed.add(slot)
            video.frame(slot, envs[slot])
    active = list(range(n))
    while active:
        batch = _stack([obs[i] for i in active])
        actions = policy.act(batch, active=active, steps=steps, latency=charge_of)
        called: set[int] = set()          # envs a call served at this step
        for call in policy.last_calls:
            for i, row in zip(call["envs"], call["rows"]):
                tracks[i]["calls"].append({"latency_s": call["latency_s"], "batch": call["batch"], **row})
                called.add(i)
        finished = []
        for row, i in enumerate(active):
            env = envs[i]
            done_early = False
            if i in called:
                speed = tracks[i]["calls"][-1].get("speed")
                if speed is not None:
                    env.speed_scale = float(speed)
            if policy.waits.get(i, 0.0) > 0:       # the robot holds while the call that serves it runs
                tracks[i]["held_s"] = tracks[i].get("held_s", 0.0) + policy.waits[i]
                done_early = env.advance(policy.waits[i])
            if done_early:
                info = env._info()
                terminated = info["is_success"]
            else:
                env.render_frames = policy.frames_needed(i)
                o, _, terminated, truncated, info = env.step(actions[row])
                obs[i] = o
                if i in filmed:
                    video.frame(i, env, info, tracks[i]["calls"])
                if keep_trajectory:
                    tracks[i]["cube"].append(o["cube_pose"][:2].tolist())
                    tracks[i]["ee"].append(o["ee_pos"].tolist())
                if not (terminated or truncated):
                    continue
            finished.append(i)
            tr = tracks[i]
            cube = np.asarray(tr["cube"])
            ee = np.asarray(tr["ee"])
            lat = [c["latency_s"] * 1000 for c in tr["calls"]]
            result = {"episode": episodes[i][0], "seed": episodes[i][1], "success": bool(info["is_success"]),
                      "steps": int(info["steps"]), "sim_time": float(info["sim_time"]),
                      "wall_time": time.perf_counter() - t0[i], "final_dist": float(info["cube_dist"]),
                      "cube_path": float(np.linalg.norm(np.diff(cube, axis=0), axis=1).sum()),
                      "ee_path": float(np.linalg.norm(np.diff(ee, axis=0), axis=1).sum()),
                      "calls": len(tr["calls"]), "latencies_ms": lat,
                      "nfe": int(sum(c.get("nfe", 0) for c in tr["calls"])),
                      "batch": [c.get("batch", 1) for c in tr["calls"]],
                      "crashed": False, "start": tr["start"], "start_yaw": tr["start_yaw"], "end": cube[-1].tolist(),
                      "held_s": float(tr.get("held_s", 0.0))}
            if cfg.latency != "none":           # what each call cost the simulated clock
                result["sim_latencies_ms"] = [1000 * c.get("sim_latency_s", 0.0) for c in tr["calls"]]
            extra = [{k: c[k] for k in ("steps", "criticality", "speed") if k in c} for c in tr["calls"]]
            if any(extra):
                result["call_log"] = extra
            if getattr(env, "variation", None):          # this episode's drawn variation
                result["variation"] = env.variation
            if keep_trajectory:
                result["trajectory"] = np.round(cube, 4).tolist()
                result["ee_trajectory"] = np.round(ee[:, :2], 4).tolist()     # the arm's path (failure modes)
            if i in filmed:
                video.finish(i, result)
            yield result
        active = [i for i in active if i not in finished]
