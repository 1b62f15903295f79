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


def _runtime(cfg: EvalConfig, shared: bool = False) -> dict:
    """Where and how a worker's network runs; a worker of a shared policy holds none."""
    if shared:
        return {"device": "cpu", "precision": "fp32", "engine": "eager"}
    return {"device": cfg.device, "precision": cfg.precision, "engine": cfg.engine, "samples": cfg.samples}


def _load(ckpt, action_steps, sampler, remote_timeout_s=30.0, runtime: dict | None = None):
    """The policy of an entry: a checkpoint (its network on ``runtime``'s device, precision
    and engine), or a policy server's ``tcp://HOST:PORT`` (the server chooses those)."""
    if str(ckpt).startswith("tcp://"):
        from dpkit.serve.remote import RemotePolicy
        policy = RemotePolicy(ckpt, timeout_s=remote_timeout_s)
    else:
        from dpkit.factory import load_policy
        from dpkit.policy.base import place
        policy = place(load_policy(ckpt, sampler=sampler), **(runtime or {"device": "cpu"}))
    if action_steps:
        policy.n_action_steps = int(action_steps)
    return policy


def _worker_main(wid, ckpt, steps, env_dict, group_size, threads, crash_hook, action_steps, sampler,
                 remote_timeout_s, runtime, tasks, results, bench):
    try:
        import torch
        torch.set_num_threads(max(1, threads))
        from dpkit.eval.gym_rollout import make_envs
        policy = _load(ckpt, action_steps, sampler, remote_timeout_s, runtime)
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
    def __init__(self, ctx, wid, args, results, bench: bool):
        self.tasks = ctx.Queue()
        self.proc = ctx.Process(target=_worker_main, args=(wid, *args, self.tasks, results, bench),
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
    policy = _load(entry.checkpoint, cfg.action_steps, cfg.sampler, cfg.remote_timeout_s, _runtime(cfg))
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


def shares_policy(cfg: EvalConfig, entry: Entry, workers_n: int, env_cfg=None) -> bool:
    """Whether the workers of ``entry`` send their calls to one shared policy (``shared_policy``).
    ``auto``: where the network runs on a GPU, unless a served policy would change the episodes:
    rtc steers the network (a served policy takes no guidance) and a measured latency would
    include the socket's round trip and the wait for the other workers' calls."""
    if workers_n == 0 or str(entry.checkpoint).startswith("tcp://") or cfg.shared_policy == "off":
        return False
    if cfg.shared_policy == "on":
        return True
    if cfg.execution == "rtc" or getattr(env_cfg, "latency", "none") == "measured":
        return False
    from dpkit.policy.base import resolve_device
    return resolve_device(cfg.device).type != "cpu"


def _first_line(exc: BaseException | None) -> str:
    text = str(exc or "").strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}" if exc is not None else "unknown reason"


class SharedPolicy:
    """An entry's policy served in this process on a free local port, its waiting calls
    (one per worker at most) answered together: ``address`` is what the workers load."""

    def __init__(self, entry: Entry, cfg: EvalConfig, workers_n: int, env_dict: dict):
        import threading

        import torch

        from dpkit.serve.server import serve
        self._threads = torch.get_num_threads()        # this process's own, restored in close()
        torch.set_num_threads(max(1, cfg.threads))
        self.stop, ready, self.server = threading.Event(), threading.Event(), None
        self.error: BaseException | None = None

        def run():
            try:
                serve(entry.checkpoint, port=0, sampler=cfg.sampler, announce=lambda line: None, stop=self.stop,
                      device=cfg.device, precision=cfg.precision, engine=cfg.engine, samples=cfg.samples,
                      gather=workers_n,
                      gather_ms=cfg.gather_ms,
                      ready=lambda s: (setattr(self, "server", s), ready.set()))
            except BaseException as exc:  # noqa: BLE001 - reported to the evaluation: check()
                self.error = exc
            finally:
                ready.set()

        self.thread = threading.Thread(target=run, name="dpkit-shared-policy", daemon=True)
        self.thread.start()
        ready.wait()
        if self.server is None:
            raise DpkitError(f"the shared policy did not start: {_first_line(self.error)}")
        self.address = self.server.address
        # The policy's own batch-1 latency (not the socket's), before any worker calls: also the
        # warm-up of a compiled policy, whose first calls compile (longer than a client waits).
        from dpkit.eval.gym_rollout import make_envs
        try:
            envs, _ = make_envs(env_dict, 1)
            try:
                self.bench = _batch1_latency(self.server.policy, envs[0], entry.steps)
            finally:
                for e in envs:
                    e.close()
        except BaseException:
            self.close()
            raise

    def check(self) -> None:
        """A one-line error if the server's thread has ended (the workers' calls would time out)."""
        if not self.thread.is_alive() and not self.stop.is_set():
            raise DpkitError(f"the shared policy stopped: {_first_line(self.error)}")

    def stats(self) -> dict:
        s = self.server
        rows = s.gathered_rows
        return {"requests": s.requests, "calls": s.calls, "gathered_calls": len(rows),
                "mean_gathered_rows": (sum(rows) / len(rows)) if rows else 0.0}

    def close(self) -> None:
        import torch
        self.stop.set()
        self.thread.join(timeout=10)
        torch.set_num_threads(self._threads)


def run_groups(entry: Entry, env_cfg: PushCubeConfig, groups: list[tuple[int, list]], cfg: EvalConfig,
               on_result, shared_stats: dict | None = None) -> dict:
    """Run groups on worker processes; ``on_result(result)`` for every episode. Returns
    the batch-1 latency (``latency_summary``) measured by the first worker. With a shared
    policy (:func:`shares_policy`) its server's counts go into ``shared_stats``."""
    bench = {}
    workers_n = max(1, min(cfg.workers, len(groups))) if cfg.workers else 0
    if workers_n == 0:
        return _run_in_process(entry, env_cfg, groups, cfg, on_result)
    ctx = _context()
    results = ctx.Queue()
    crash_hook = (int(cfg.crash_episode), str(Path(cfg.out) / CRASH_MARKER))    # fault injection (tests)
    spec = video_spec(cfg, entry, env_cfg)
    shared, workers = None, {}
    try:
        if shares_policy(cfg, entry, workers_n, env_cfg):
            shared = SharedPolicy(entry, cfg, workers_n, to_dict(env_cfg))
            bench = shared.bench
        args = (shared.address if shared else entry.checkpoint, entry.steps, to_dict(env_cfg), cfg.group,
                max(1, cfg.threads), crash_hook, cfg.action_steps, cfg.sampler, cfg.remote_timeout_s,
                _runtime(cfg, shared is not None))
        workers = {w: _Worker(ctx, w, args, results, w == 0 and shared is None) for w in range(workers_n)}
        return _supervise(workers, ctx, args, results, groups, cfg, spec, on_result, bench, shared)
    finally:
        _stop(workers.values())
        if shared is not None:
            if shared_stats is not None:
                shared_stats.update(shared.stats())
            shared.close()


def _supervise(workers: dict, ctx, args, results, groups, cfg: EvalConfig, spec, on_result, bench: dict,
               shared: SharedPolicy | None) -> dict:
    """Hand out the groups, collect the episodes, replace crashed workers (in ``workers``, which
    the caller stops); the batch-1 latency."""
    workers_n = len(workers)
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

    while len(done_groups) < len(groups):
        try:
            handle(results.get(timeout=0.5))
        except queue.Empty:
            pass
        if shared is not None:
            shared.check()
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
            workers[next_id] = _Worker(ctx, next_id, args, results, False)
            next_id += 1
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
