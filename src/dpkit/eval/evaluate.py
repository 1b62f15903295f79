"""``dpkit eval``: closed-loop evaluation of one or more policies (SPEC §8).

Every policy sees the same seeded list of episodes. Episodes are cut into groups
of ``group`` (run in lockstep in one process with batched policy calls); groups go
to ``workers`` processes, each with its own copy of the policy and its envs. Since
the groups do not depend on the number of workers and every episode is seeded,
the results do not either.

Results are written as they come (``DIR/<policy>/episodes.jsonl``, then
``DIR/summary.json``); an interrupted evaluation resumes where it stopped (whole
groups are re-run, finished episodes are kept). A worker that dies is replaced,
the episodes it was running are marked ``crashed`` (counted as failures) and the
evaluation goes on.
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import queue
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dpkit.config import DpkitError, from_dict, load_recipe, save_config, to_dict
from dpkit.envs.config import PushCubeConfig
from dpkit.envs.vary import parse as parse_vary
from dpkit.envs.generic import GymConfig
from dpkit.eval.seeds import expand as seed_runs_of, seed_groups, stem as policy_stem
from dpkit.eval.stats import latency_summary, read_episodes, wilson_interval
from dpkit.policy.checkpoint import read_meta, resolve, size_mb
from dpkit.provenance import versions
from dpkit.record.recorder import episode_seed

VARIANTS = ("push", "time-critical", "checkpoint")


@dataclass
class EvalConfig:
    """Evaluate policies in closed loop over seeded episodes."""

    checkpoints: list[str] = field(default_factory=list)     # CKPT or CKPT@K
    out: str = ""
    episodes: int = 100
    steps: list[int] = field(default_factory=list)     # denoising steps; several: one entry each
    seed: int = 0
    workers: int = 1
    group: int = 8
    variant: str = "checkpoint"     # the checkpoint's env, or push | time-critical
    vary: list[str] = field(default_factory=list)   # per-episode variations (docs/generalisation.md)
    latency: str = ""               # override: none | measured | fixed
    fixed_latency_s: float = 0.0
    env_overrides: dict[str, Any] = field(default_factory=dict)
    gym: GymConfig = field(default_factory=GymConfig)   # any gymnasium env (--env-id), docs/generic-envs.md
    names: list[str] = field(default_factory=list)
    trajectories: bool = True
    progress: bool = True
    threads: int = 1                # torch threads per worker (results depend on it, not on workers)
    action_steps: int = 0           # executed actions per chunk; 0: the policy's own (8)
    plots: bool = True

    def validate(self) -> None:
        if not self.checkpoints:
            raise DpkitError("eval needs at least one checkpoint")
        if not self.out:
            raise DpkitError("eval needs --out DIR")
        if self.episodes < 1 or self.group < 1 or self.workers < 0:
            raise DpkitError("episodes and group must be positive, workers non-negative")
        if self.variant not in VARIANTS:
            raise DpkitError(f"unknown env '{self.variant}' (known: {', '.join(VARIANTS)})")
        if self.latency not in ("", "none", "measured", "fixed"):
            raise DpkitError(f"unknown latency mode '{self.latency}'")
        if any(k < 1 for k in self.steps):
            raise DpkitError("steps must be positive")
        self.vary = list(self.vary)
        parse_vary(self.vary)           # a bad spec fails here, in one line


@dataclass
class Entry:
    """One evaluated policy: a checkpoint at a number of steps."""

    name: str
    checkpoint: str
    steps: int | None
    meta: dict


def env_config_for(cfg: EvalConfig, meta: dict) -> PushCubeConfig | GymConfig:
    from dpkit.eval.gym_rollout import gym_config_for, wants_gym
    if wants_gym(cfg.gym, meta):
        return gym_config_for(cfg.gym, meta)
    base = dict(meta.get("env_config") or {})
    if cfg.variant == "push":
        base.update(time_limit_s=None, latency="none")
    elif cfg.variant == "time-critical":
        base.update(time_limit_s=5.0, latency="measured")
    if cfg.latency:
        base["latency"] = cfg.latency
    if cfg.fixed_latency_s:
        base["fixed_latency_s"] = cfg.fixed_latency_s
    base["vary"] = list(cfg.vary)       # the evaluation's own, never the training data's
    base.update(cfg.env_overrides)
    images = [k for k in ("rgb", "seg", "wrist") if k in meta["policy_config"]["obs"]]
    base["obs"] = ["state"] + images
    env = from_dict(PushCubeConfig, base)
    if env.action_mode != meta.get("action_mode", env.action_mode):
        raise DpkitError(f"policy was trained with '{meta.get('action_mode')}' actions, env uses '{env.action_mode}'")
    return env


def make_entries(cfg: EvalConfig) -> list[Entry]:
    entries, seen = [], set()
    steps_list = cfg.steps or [None]
    k = 0
    from dpkit.policy.diffusion_policy import load_policy
    for ckpt in seed_runs_of(cfg.checkpoints):      # a multi-seed training dir: each seed
        own_steps = None
        head, at, tail = ckpt.rpartition("@")       # CKPT@K: this checkpoint at K steps
        if at and tail.isdigit() and not Path(ckpt).exists():
            ckpt, own_steps = head, [int(tail)]
        meta = read_meta(ckpt)
        p = resolve(ckpt)
        load_policy(p)          # fail here, in one line, not later inside a worker
        stem = policy_stem(p)
        for steps in own_steps or steps_list:
            if k < len(cfg.names):
                name = cfg.names[k]
            else:
                name = stem + (f"-k{steps}" if steps else "")
            name = re.sub(r"[^A-Za-z0-9_.@+-]", "_", name)
            base, j = name, 2
            while name in seen:
                name, j = f"{base}-{j}", j + 1
            seen.add(name)
            entries.append(Entry(name, str(p), steps, meta))
            k += 1
    return entries


# ---------------------------------------------------------------- workers
def _load(ckpt, action_steps):
    from dpkit.policy.diffusion_policy import load_policy
    policy = load_policy(ckpt)
    if action_steps:
        policy.n_action_steps = int(action_steps)
    return policy


def _worker_main(wid, ckpt, steps, env_dict, group_size, threads, crash_hook, action_steps, tasks, results,
                 bench):
    try:
        import torch
        torch.set_num_threads(max(1, threads))
        from dpkit.eval.gym_rollout import make_envs
        policy = _load(ckpt, action_steps)
        envs, run_group = make_envs(env_dict, group_size)
        if bench:
            results.put(("bench", wid, None, _batch1_latency(policy, envs[0], steps)))
    except Exception as exc:  # noqa: BLE001 - reported to the parent as one line
        results.put(("error", wid, None, f"{type(exc).__name__}: {exc}"))
        return
    results.put(("ready", wid, None, None))
    crash_on, marker = crash_hook      # test hook: die once when this episode ends
    while True:
        task = tasks.get()
        if task is None:
            return
        gid, episodes, keep = task
        for res in run_group(policy, envs, episodes, steps=steps, keep_trajectory=keep):
            if crash_on is not None and res["episode"] == int(crash_on) and not Path(marker).exists():
                Path(marker).write_text("crashed")
                os._exit(3)
            results.put(("episode", wid, gid, res))
        results.put(("group_done", wid, gid, None))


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
        ctx.set_forkserver_preload(["dpkit.eval.rollout", "dpkit.policy.diffusion_policy",
                                    "dpkit.envs.push_cube"])
        return ctx
    return mp.get_context("spawn")


def crashed_result(idx: int, seed: int) -> dict:
    return {"episode": idx, "seed": seed, "success": False, "crashed": True, "steps": 0, "sim_time": 0.0,
            "wall_time": 0.0, "final_dist": float("nan"), "cube_path": 0.0, "ee_path": 0.0, "calls": 0,
            "latencies_ms": [], "nfe": 0, "batch": []}


def _run_groups(entry: Entry, env_cfg: PushCubeConfig, groups: list[tuple[int, list]], cfg: EvalConfig,
                on_result, bar) -> dict:
    """Run groups on worker processes; ``on_result(result)`` for every episode."""
    bench = {}
    workers_n = max(1, min(cfg.workers, len(groups))) if cfg.workers else 0
    threads = max(1, cfg.threads)
    if workers_n == 0:                        # in-process (debugging, profiling)
        import torch
        torch.set_num_threads(threads)
        from dpkit.eval.gym_rollout import make_envs
        policy = _load(entry.checkpoint, cfg.action_steps)
        envs, run_group = make_envs(to_dict(env_cfg), cfg.group)
        bench = _batch1_latency(policy, envs[0], entry.steps)
        for gid, episodes in groups:
            for res in run_group(policy, envs, episodes, steps=entry.steps, keep_trajectory=cfg.trajectories):
                on_result(res)
        for e in envs:
            e.close()
        return bench
    ctx = _context()
    results = ctx.Queue()
    crash_hook = (os.environ.get("DPKIT_TEST_CRASH_EPISODE"),
                  os.environ.get("DPKIT_TEST_CRASH_MARKER", "dpkit-crash-marker"))
    args = (entry.checkpoint, entry.steps, to_dict(env_cfg), cfg.group, threads, crash_hook, cfg.action_steps)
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
            w.tasks.put((gid, eps, cfg.trajectories))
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
        for w in workers.values():
            if w.proc.is_alive():
                try:
                    w.tasks.put(None)
                except (OSError, ValueError):
                    pass
        deadline = time.time() + 5
        for w in workers.values():
            w.proc.join(timeout=max(0.1, deadline - time.time()))
            if w.proc.is_alive():
                w.proc.terminate()
    return bench


# ---------------------------------------------------------------- summary
def summarize(entry: Entry, records: list[dict], bench: dict, elapsed: float, env_cfg: PushCubeConfig) -> dict:
    import numpy as np
    n = len(records)
    succ = sum(r["success"] for r in records)
    lo, hi = wilson_interval(succ, n)
    lat = [x for r in records for x in r.get("latencies_ms", [])]
    ran = [r for r in records if not r.get("crashed")]
    total_steps = sum(r["steps"] for r in ran)
    meta = entry.meta
    mean = (lambda xs: float(np.mean(xs)) if len(xs) else float("nan"))
    out = {
        "name": entry.name, "checkpoint": entry.checkpoint, "kind": meta.get("kind", "diffusion"),
        "steps": entry.steps or meta.get("default_steps"), "sampler": meta.get("sampler"),
        "episodes": n, "successes": succ, "success_rate": succ / n if n else float("nan"),
        "ci95": [lo, hi], "crashed": sum(1 for r in records if r.get("crashed")),
        "latency_ms": latency_summary(np.asarray(lat) / 1000.0),
        "latency_batch1_ms": bench or None,
        "mean_batch": mean([b for r in ran for b in r.get("batch", [])]),
        "episode_wall_s": mean([r["wall_time"] for r in ran]),
        "episode_sim_s": mean([r["sim_time"] for r in ran]),
        "trajectory_steps": mean([r["steps"] for r in ran]),
        "trajectory_steps_success": mean([r["steps"] for r in ran if r["success"]]),
        "cube_path_m": mean([r["cube_path"] for r in ran]),
        "nfe_per_call": (sum(r["nfe"] for r in ran) / max(1, sum(r["calls"] for r in ran))),
        "steps_per_second": total_steps / elapsed if elapsed > 0 else float("nan"),
        "eval_seconds": elapsed,
        "parameters": meta.get("parameters"), "checkpoint_mb": size_mb(entry.checkpoint),
        "train_loss": meta.get("train_loss"), "val_loss": meta.get("val_loss"),
        "train_seconds": meta.get("train_seconds"),
        "distillation": meta.get("distillation"),
        "env": {"time_limit_s": env_cfg.time_limit_s, "latency": env_cfg.latency,
                "fixed_latency_s": env_cfg.fixed_latency_s, "max_steps": env_cfg.max_steps},
    }
    return out


def evaluate(cfg: EvalConfig) -> dict:
    from tqdm import tqdm

    cfg.validate()
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    saved = out / "eval_config.yaml"
    if saved.exists():
        old = load_recipe(saved)
        old.setdefault("vary", [])
        old.setdefault("env_overrides", {})
        old.setdefault("variant", "checkpoint")
        for key in ("episodes", "seed", "group", "vary", "variant", "env_overrides"):     # or the episodes would mix
            if old.get(key) != getattr(cfg, key):
                raise DpkitError(f"{out} holds an evaluation with {key}={old.get(key)} (now {getattr(cfg, key)}); "
                                 f"use another --out")
    save_config(cfg, saved)
    entries = make_entries(cfg)
    seeds = [(i, episode_seed(cfg.seed, i)) for i in range(cfg.episodes)]
    all_groups = [(g, seeds[s:s + cfg.group]) for g, s in enumerate(range(0, cfg.episodes, cfg.group))]
    summaries = []
    summary_path = out / "summary.json"
    prior = {}
    if summary_path.exists():
        try:
            prior = {p["name"]: p for p in json.loads(summary_path.read_text()).get("policies", [])}
        except ValueError:
            prior = {}
    for entry in entries:
        env_cfg = env_config_for(cfg, entry.meta)
        pdir = out / entry.name
        pdir.mkdir(exist_ok=True)
        ep_path = pdir / "episodes.jsonl"
        records = {r["episode"]: r for r in read_episodes(ep_path) if r["episode"] < cfg.episodes}
        ep_path.write_text("".join(json.dumps(r) + "\n" for r in records.values()))
        todo = [(g, eps) for g, eps in all_groups if any(i not in records for i, _ in eps)]
        bar = tqdm(total=cfg.episodes, initial=len(records), desc=f"eval {entry.name}", unit="ep",
                   disable=not cfg.progress)
        log = open(ep_path, "a")

        def on_result(res, log=log, records=records, bar=bar):
            if res["episode"] in records:
                return
            records[res["episode"]] = res
            log.write(json.dumps(res) + "\n")
            log.flush()
            bar.update(1)
            succ = sum(r["success"] for r in records.values())
            bar.set_postfix(success=f"{succ}/{len(records)}")

        t0 = time.perf_counter()
        try:
            bench = _run_groups(entry, env_cfg, todo, cfg, on_result, bar) if todo else {}
        finally:
            log.close()
            bar.close()
        elapsed = time.perf_counter() - t0
        if not todo and entry.name in prior:
            bench = prior[entry.name].get("latency_batch1_ms") or {}
            elapsed = prior[entry.name].get("eval_seconds", elapsed)
        ordered = [records[i] for i in sorted(records)]
        summary = summarize(entry, ordered, bench, elapsed, env_cfg)
        summary["workers"], summary["group"] = cfg.workers, cfg.group
        summary["vary"] = list(cfg.vary)
        summary["train_vary"] = list((entry.meta.get("env_config") or {}).get("vary") or [])
        summary["versions"] = versions()
        summaries.append(summary)
        (pdir / "summary.json").write_text(json.dumps(summary, indent=1))
        _write_summary(summary_path, cfg, summaries)
    if cfg.plots and isinstance(env_cfg, PushCubeConfig):     # cube trajectories: the push-cube task only
        from dpkit.eval.plots import plot_evaluation
        plot_evaluation(out, [s["name"] for s in summaries], env_cfg)
    return json.loads(summary_path.read_text())


def _write_summary(path: Path, cfg: EvalConfig, summaries: list[dict]) -> None:
    doc = {"format": "dpkit-eval", "episodes": cfg.episodes, "seed": cfg.seed, "group": cfg.group,
           "policies": summaries, "seed_groups": seed_groups(summaries)}
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(doc, indent=1))
    os.replace(tmp, path)
