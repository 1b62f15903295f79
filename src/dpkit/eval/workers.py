"""Running groups of episodes: in worker processes (each with its own copy of the
policy and its envs, started from a forkserver) or in this process (``workers=0``).

A worker that dies is replaced; the episodes of its group that it had not sent are
reported as ``crashed`` (counted as failures) and the evaluation goes on.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import queue
import time
from pathlib import Path

from dpkit.config import DpkitError, to_dict
from dpkit.envs.config import PushCubeConfig
from dpkit.eval.config import EvalConfig, Entry
from dpkit.eval.video import make_hook, video_spec
from dpkit.stats import latency_summary


CRASH_MARKER = "crash-injected"     # in OUT: EvalConfig.crash_episode's worker has exited once


def _load(ckpt, action_steps, sampler, remote_timeout_s=30.0, device="cpu"):
    """The policy of an entry: a checkpoint (its network on ``device``), or a policy server's
    ``tcp://HOST:PORT`` (the server chooses its device)."""
    if str(ckpt).startswith("tcp://"):
        from dpkit.serve.remote import RemotePolicy
        policy = RemotePolicy(ckpt, timeout_s=remote_timeout_s)
    else:
        from dpkit.factory import load_policy
        from dpkit.policy.base import resolve_device
        policy = load_policy(ckpt, sampler=sampler)
        dev = resolve_device(device)
        if dev.type != "cpu":
            policy = policy.to(dev)
    if action_steps:
        policy.n_action_steps = int(action_steps)
    return policy


def _worker_main(wid, ckpt, steps, env_dict, group_size, threads, crash_hook, action_steps, sampler,
                 remote_timeout_s, device, tasks, results, bench):
    try:
        import torch
        torch.set_num_threads(max(1, threads))
        from dpkit.eval.gym_rollout import make_envs
        policy = _load(ckpt, action_steps, sampler, remote_timeout_s, device)
        envs, run_group = make_envs(env_dict, group_size)
        if bench:
            results.put(("bench", wid, None, _batch1_latency(policy, envs[0], steps)))
    except Exception as exc:  # noqa: BLE001 - reported to the parent as one line
        results.put(("error", wid, None, f"{type(exc).__name__}: {exc}"))
        return
    results.put(("ready", wid, None, None))
    crash_on, marker = crash_hook      # EvalConfig.crash_episode: die once when this episode ends
    while True:
        task = tasks.get()
        if task is None:
            return
        gid, episodes, keep, spec, execution = task
        film = {"video": make_hook(spec)} if spec else {}      # dpkit.eval.video: --videos
        film.update(execution)
        for res in run_group(policy, envs, episodes, steps=steps, keep_trajectory=keep, **film):
            if crash_on >= 0 and res["episode"] == crash_on and not Path(marker).exists():
                Path(marker).write_text("crashed")
                os._exit(3)
            results.put(("episode", wid, gid, res))
        results.put(("group_done", wid, gid, None))


def _execution(cfg: EvalConfig) -> dict:
    """The rollout's execution arguments (none for sync: gymnasium envs run sync only)."""
    if cfg.execution == "sync":
        return {}
    return {"execution": cfg.execution, "reanchor": bool(cfg.reanchor), "seam_spread": bool(cfg.seam_spread),
            "rtc_finish": cfg.rtc_finish}


def _batch1_latency(policy, env, steps, n: int = 20) -> dict:
    """predict_chunk at batch 1 on a real observation, n timed calls after 3 warm-ups."""
    import numpy as np
    env.render_frames = True
    obs, _ = env.reset(seed=0)
    hist = {k: np.stack([obs[k]] * policy.n_obs_steps)[None] for k in policy.obs_keys}
    times = []
    for i in range(n + 3):
        t = time.perf_counter()
        policy.predict_chunk(hist, steps=steps)
        if i >= 3:
            times.append(time.perf_counter() - t)
    return latency_summary(times)


class _Worker:
    def __init__(self, ctx, wid, args, results):
        self.tasks = ctx.Queue()
        self.proc = ctx.Process(target=_worker_main, args=(wid, *args, self.tasks, results, wid == 0),
                                daemon=True)
        self.proc.start()
        self.group: int | None = None
        self.ready = False


def _context():
    """Workers start from a fresh forkserver, not by forking this process: a parent
    that has run torch (e.g. trained a policy) holds an OpenMP pool that a forked
    child deadlocks on."""
    if "forkserver" in mp.get_all_start_methods():
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(["dpkit.eval.rollout", "dpkit.factory", "dpkit.envs.push_cube"])
        return ctx
    return mp.get_context("spawn")


def crashed_result(idx: int, seed: int) -> dict:
    return {"episode": idx, "seed": seed, "success": False, "crashed": True, "steps": 0, "sim_time": 0.0,
            "wall_time": 0.0, "final_dist": float("nan"), "cube_path": 0.0, "ee_path": 0.0, "calls": 0,
            "latencies_ms": [], "nfe": 0, "batch": []}


def _run_in_process(entry: Entry, env_cfg: PushCubeConfig, groups: list[tuple[int, list]], cfg: EvalConfig,
                    on_result) -> dict:
    """The groups in this process, one after another (debugging, profiling)."""
    import torch
    torch.set_num_threads(max(1, cfg.threads))
    from dpkit.eval.gym_rollout import make_envs
    policy = _load(entry.checkpoint, cfg.action_steps, cfg.sampler, cfg.remote_timeout_s, cfg.device)
    envs, run_group = make_envs(to_dict(env_cfg), cfg.group)
    bench = _batch1_latency(policy, envs[0], entry.steps)
    spec = video_spec(cfg, entry, env_cfg)
    for gid, episodes in groups:
        film = {"video": make_hook(spec)} if spec else {}
        film.update(_execution(cfg))
        for res in run_group(policy, envs, episodes, steps=entry.steps, keep_trajectory=cfg.trajectories, **film):
            on_result(res)
    for e in envs:
        e.close()
    if hasattr(policy, "close"):        # a RemotePolicy's socket
        policy.close()
    return bench


def run_groups(entry: Entry, env_cfg: PushCubeConfig, groups: list[tuple[int, list]], cfg: EvalConfig,
               on_result) -> dict:
    """Run groups on worker processes; ``on_result(result)`` for every episode. Returns
    the batch-1 latency (``latency_summary``) measured by the first worker."""
    bench = {}
    workers_n = max(1, min(cfg.workers, len(groups))) if cfg.workers else 0
    if workers_n == 0:
        return _run_in_process(entry, env_cfg, groups, cfg, on_result)
    ctx = _context()
    results = ctx.Queue()
    crash_hook = (int(cfg.crash_episode), str(Path(cfg.out) / CRASH_MARKER))    # fault injection (tests)
    spec = video_spec(cfg, entry, env_cfg)
    args = (entry.checkpoint, entry.steps, to_dict(env_cfg), cfg.group, max(1, cfg.threads), crash_hook,
            cfg.action_steps, cfg.sampler, cfg.remote_timeout_s, cfg.device)
    workers = {w: _Worker(ctx, w, args, results) for w in range(workers_n)}
    pending = list(groups)
    episodes_of = dict(groups)
    seen: dict[int, set] = {gid: set() for gid, _ in groups}
    done_groups: set[int] = set()
    next_id = workers_n
    crashes = 0

    def assign(w: _Worker) -> None:
        if pending:
            gid, eps = pending.pop(0)
            w.group = gid
            w.tasks.put((gid, eps, cfg.trajectories, spec, _execution(cfg)))
        else:
            w.group = None
            w.tasks.put(None)

    def handle(msg) -> None:
        nonlocal bench
        kind, wid, gid, payload = msg
        if kind == "error":
            raise DpkitError(f"evaluation worker failed: {payload}")
        if kind == "bench":
            bench = payload
        elif kind == "ready" and wid in workers:
            workers[wid].ready = True
            assign(workers[wid])
        elif kind == "episode":
            seen[gid].add(payload["episode"])
            on_result(payload)
        elif kind == "group_done":
            done_groups.add(gid)
            if wid in workers:
                assign(workers[wid])

    try:
        while len(done_groups) < len(groups):
            try:
                handle(results.get(timeout=0.5))
            except queue.Empty:
                pass
            for wid_, w in list(workers.items()):
                if w.proc.is_alive() or w.proc.exitcode == 0:
                    continue
                # A crashed worker: take in what it sent before dying, mark the rest of its
                # group as crashed, replace it.
                while True:
                    try:
                        handle(results.get(timeout=0.2))
                    except queue.Empty:
                        break
                crashes += 1
                if crashes > 3 * max(1, len(groups)):
                    raise DpkitError("evaluation workers keep crashing; giving up")
                if w.group is not None and w.group not in done_groups:
                    for idx, seed in episodes_of[w.group]:
                        if idx not in seen[w.group]:
                            on_result(crashed_result(idx, seed))
                    done_groups.add(w.group)
                del workers[wid_]
                workers[next_id] = _Worker(ctx, next_id, args, results)
                next_id += 1
    finally:
        _stop(workers.values())
    return bench


def _stop(workers) -> None:
    """Ask the live workers to finish; terminate whichever has not within 5 s."""
    workers = list(workers)
    for w in workers:
        if w.proc.is_alive():
            try:
                w.tasks.put(None)
            except (OSError, ValueError):
                pass
    deadline = time.time() + 5
    for w in workers:
        w.proc.join(timeout=max(0.1, deadline - time.time()))
        if w.proc.is_alive():
            w.proc.terminate()
