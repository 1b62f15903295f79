"""``dpkit record``: run demonstrations in the sim and append them to a store.

Scripted experts run in parallel worker processes, one env each; episode ``i``
always gets the seed ``episode_seed(seed, i)`` and results are appended in episode
order, so the store does not depend on the number of workers. With ``vary`` the env
draws each episode's variation from that seed too (docs/generalisation.md); the spec
is kept in the store's ``env_config.vary`` and, resolved, in its ``vary`` attribute. Only successful
demonstrations are kept unless ``keep_failed`` is set.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import time
from dataclasses import dataclass, field

import numpy as np

from dpkit.config import DpkitError, check_seed, check_workers, from_dict, merge, to_dict
from dpkit.envs.config import PushCubeConfig
from dpkit.stats import wilson_interval
from dpkit.provenance import versions
from dpkit.seeding import episode_seed
from dpkit.record.grid import GridExpert
from dpkit.record.session import STRATEGIES, log_session, next_attempt, open_or_create, record_step
from dpkit.record.smooth import SmoothExpert
from dpkit.record.starts import STARTS, even_start

SCRIPTED = ("smooth", "grid", "fast")
TELEOP = ("teleop-sliders", "teleop-mouse")
VARIANTS = ("push", "time-critical")
MAX_EPISODES = 10**7        # per run: more is a typo (10^7 episodes take weeks)
JOBS_AT_ONCE = 10_000       # attempts handed to the pool at a time (memory bound, same results)
TIME_CRITICAL_BASE = {"expert": "fast",
                      "env": {"time_limit_s": 5.0, "action_mode": "joints", "latency": "measured"}}


@dataclass
class RecordConfig:
    """Record demonstrations into a zarr store (appends when it exists)."""

    out: str = ""
    expert: str = "smooth"
    episodes: int = 10
    obs: tuple[str, ...] = ("state",)
    seed: int = 0
    workers: int = 0            # 0: one per CPU core
    keep_failed: bool = False
    jitter: float = 0.0         # std (m) of Gaussian noise on each commanded EE target: a shaky, teleop-like hand
    starts: str = "random"      # random (the env's own draw) | even (a shifted Halton set over the start region)
    variant: str = "push"       # push | time-critical (sets the env defaults below)
    vary: tuple[str, ...] = ()  # per-episode variations (augmentation), e.g. colour-shift,cube_size=random
    env: PushCubeConfig = field(default_factory=PushCubeConfig)
    progress: bool = True

    def validate(self) -> None:
        if not self.out:
            raise DpkitError("record needs --out DATA.zarr")
        if self.expert not in SCRIPTED + TELEOP:
            raise DpkitError(f"unknown expert '{self.expert}' (known: {', '.join(SCRIPTED + TELEOP)})")
        if self.variant not in VARIANTS:
            raise DpkitError(f"unknown variant '{self.variant}' (known: {', '.join(VARIANTS)})")
        if self.episodes < 1:
            raise DpkitError("--episodes must be at least 1")
        if self.episodes > MAX_EPISODES:
            raise DpkitError(f"--episodes {self.episodes} is more than one recording takes "
                             f"({MAX_EPISODES:,}); record in several runs (they append)")
        if not 0.0 <= self.jitter <= 0.05:
            raise DpkitError(f"--jitter {self.jitter}: expected a std in metres between 0 and 0.05")
        if self.jitter and self.expert not in SCRIPTED:
            raise DpkitError("--jitter shakes a scripted expert's hand; a teleop recording has a real one")
        if self.starts not in STARTS:
            raise DpkitError(f"unknown --starts '{self.starts}' (known: {', '.join(STARTS)})")
        if self.starts != "random" and self.expert not in SCRIPTED:
            raise DpkitError("--starts even places a scripted expert's cube; a teleop session resets its own")
        check_seed(self.seed, "--seed")
        check_workers(self.workers, "--workers")
        self.env.obs = tuple(self.obs)
        if self.vary:
            self.env.vary = tuple(self.vary)
        self.env.validate()


def record_config(values: dict) -> RecordConfig:
    """The record config of a mapping (a recipe step, the quickstart): with ``variant:
    time-critical`` the variant's expert and env defaults (TIME_CRITICAL_BASE) lie below
    the given values, as ``dpkit record --variant time-critical`` puts them."""
    if values.get("variant") == "time-critical":
        values = merge(TIME_CRITICAL_BASE, values)
    return from_dict(RecordConfig, values)


def make_expert(name: str, cfg: PushCubeConfig, rng: np.random.Generator):
    if name == "smooth":
        return SmoothExpert(cfg, rng)
    if name == "fast":
        return SmoothExpert(cfg, rng, fast=True)
    if name == "grid":
        return GridExpert(cfg, rng)
    raise DpkitError(f"'{name}' is not a scripted expert")


def run_expert_episode(env, expert_name: str, seed: int, jitter: float = 0.0,
                       start: tuple[float, float] | None = None) -> tuple[dict[str, np.ndarray], dict]:
    """One episode of a scripted expert; returns the step arrays and episode facts.
    ``start``: the cube's (x, y) (else the env draws it from the seed). ``jitter`` > 0 adds
    Gaussian noise of that std (m) to each commanded EE target, drawn from its own generator
    of the episode seed (the expert's own draws stay as they were); the store records the
    shaken target, which is what the robot was told to do."""
    rng = np.random.default_rng(seed)
    shake = np.random.default_rng([seed, 1]) if jitter > 0 else None
    obs, info = env.reset(seed=seed, options=None if start is None else {"cube_xy": start})
    expert = make_expert(expert_name, env.cfg, rng)
    expert.reset(obs)
    steps: dict[str, list] = {}
    for _ in range(env.cfg.max_steps):
        target = expert.act(obs)
        if shake is not None:
            target = np.asarray(target, np.float64) + shake.normal(0.0, jitter, size=np.shape(target))
        obs, _, terminated, truncated, info = record_step(env, obs, target, steps)
        if terminated or truncated:
            break
    arrays = {k: np.stack(v) for k, v in steps.items()}
    facts = {"success": bool(info["is_success"]), "steps": int(info["steps"]),
             "sim_time": float(info["sim_time"]), "strategy": expert.strategy,
             "events": list(getattr(expert, "events", []))}
    return arrays, facts


# Worker processes keep one env for all their episodes.
_WORKER_ENV = None
_WORKER_ERROR: str | None = None


def _worker_init(env_cfg: dict) -> None:
    # An exception escaping a Pool initializer makes the pool respawn workers
    # forever; keep it and report it with the first job instead.
    global _WORKER_ENV, _WORKER_ERROR
    try:
        from dpkit.envs.push_cube import PushCubeEnv
        _WORKER_ENV = PushCubeEnv(from_dict(PushCubeConfig, env_cfg))
    except Exception as exc:  # noqa: BLE001 - re-raised in _worker_run
        _WORKER_ERROR = f"{type(exc).__name__}: {exc}"


def _worker_run(job: tuple[str, int, int, float, tuple[float, float] | None]):
    if _WORKER_ERROR is not None:
        raise RuntimeError(f"recording worker failed to start: {_WORKER_ERROR}")
    expert, seed, index, jitter, start = job
    arrays, facts = run_expert_episode(_WORKER_ENV, expert, seed, jitter, start)
    return index, seed, arrays, facts


def _episode_meta(seed: int, facts: dict, attempt: int) -> dict:
    events = facts["events"]
    return {"seed": int(seed), "attempt": int(attempt), "success": int(facts["success"]), "steps": int(facts["steps"]),
            "strategy": STRATEGIES.index(facts["strategy"]),
            "nudge": int("nudge" in events), "overshoot": int("overshoot" in events)}


def _attempts(pool, cfg: RecordConfig, first: int, n: int):
    """The results of attempts ``first .. first + n - 1``, in order; the jobs are made
    ``JOBS_AT_ONCE`` at a time (``Pool.imap`` takes in its whole input at once)."""
    for lo in range(first, first + n, JOBS_AT_ONCE):
        jobs = [(cfg.expert, episode_seed(cfg.seed, i), i, cfg.jitter, _start(cfg, i))
                for i in range(lo, min(lo + JOBS_AT_ONCE, first + n))]
        yield from (pool.imap(_worker_run, jobs, chunksize=1) if pool else map(_worker_run, jobs))


def _start(cfg: RecordConfig, index: int) -> tuple[float, float] | None:
    """The cube's start of attempt ``index`` (None: the env's reset draws it)."""
    if cfg.starts == "even":
        return even_start(cfg.seed, index, cfg.env.start_x, cfg.env.start_y)
    return None


def record(cfg: RecordConfig) -> dict:
    """Add ``cfg.episodes`` episodes to the store and return a summary.

    Without ``keep_failed`` attempts go on until that many were successful (in
    rounds of the missing number, so the kept episodes are the first successes
    in attempt order whatever the number of workers); with it, exactly
    ``cfg.episodes`` attempts are made and all are stored.
    """
    from tqdm import tqdm

    cfg.validate()
    if cfg.expert in TELEOP:
        from dpkit.record.teleop import record_teleop
        return record_teleop(cfg)
    store = open_or_create(cfg.out, cfg.env)      # holds the store's write lock until store.close()
    try:
        return _record_into(store, cfg, tqdm)
    finally:
        store.close()


def _record_into(store, cfg: RecordConfig, tqdm) -> dict:
    start = next_attempt(store)
    workers = max(1, cfg.workers or os.cpu_count() or 1)
    max_attempts = 3 * cfg.episodes + 20
    counts = {s: 0 for s in STRATEGIES}
    attempts = kept = succeeded = 0
    t0 = time.perf_counter()
    bar = tqdm(total=cfg.episodes, desc=f"record {cfg.expert}", unit="ep", disable=not cfg.progress)
    env_dict = to_dict(cfg.env)
    pool = None
    if workers > 1:
        ctx = mp.get_context("fork") if hasattr(os, "fork") else mp.get_context("spawn")
        pool = ctx.Pool(workers, initializer=_worker_init, initargs=(env_dict,))
    else:
        _worker_init(env_dict)
    try:
        while kept < cfg.episodes and attempts < max_attempts:
            n = min(cfg.episodes - kept, max_attempts - attempts)
            for index, seed, arrays, facts in _attempts(pool, cfg, start + attempts, n):
                attempts += 1
                succeeded += facts["success"]
                counts[facts["strategy"]] += 1
                if (facts["success"] or cfg.keep_failed) and kept < cfg.episodes:
                    store.append_episode(arrays, _episode_meta(seed, facts, index))
                    kept += 1
                    bar.update(1)
                bar.set_postfix(success=f"{succeeded}/{attempts}")
    finally:
        if pool is not None:
            pool.terminate()
        bar.close()
        # Sessions are logged even when interrupted: the store holds what was appended.
        lo, hi = wilson_interval(succeeded, attempts)
        session = {"expert": cfg.expert, "seed": cfg.seed, "first_attempt": start, "attempts": attempts,
                   "successes": succeeded, "kept": kept, "strategies": counts, "vary": list(cfg.env.vary),
                   "jitter": cfg.jitter, "starts": cfg.starts, "versions": versions()}
        log_session(store, cfg, start, attempts, session)
    if kept < cfg.episodes:
        raise DpkitError(f"expert '{cfg.expert}' succeeded only {succeeded} times in {attempts} attempts; "
                         f"stored {kept} of {cfg.episodes} episodes")
    return {"store": cfg.out, "attempts": attempts, "successes": succeeded,
            "success_rate": succeeded / max(attempts, 1), "ci95": [lo, hi], "kept": kept,
            "episodes_in_store": store.n_episodes, "steps_in_store": store.n_steps,
            "strategies": counts, "seconds": time.perf_counter() - t0}
