"""What ``dpkit eval`` evaluates: its options, the policies (checkpoints or policy
servers, names, step counts) and the env each one runs in (docs/evaluation.md,
docs/policy-server.md)."""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dpkit.config import DpkitError, check_seed, check_workers, from_dict
from dpkit.envs.config import IMAGE_KEYS, PushCubeConfig
from dpkit.envs.generic import GymConfig
from dpkit.envs.vary import parse as parse_vary
from dpkit.eval.seeds import expand as seed_runs_of, stem as policy_stem
from dpkit.policy.checkpoint import read_meta, resolve
from dpkit.serve.protocol import TIMEOUT_S, endpoint, parse_address

VARIANTS = ("push", "time-critical", "checkpoint")


def known_samplers() -> tuple[str, ...]:
    """The sampler names a policy can be loaded with (dpkit.policy.samplers' registry)."""
    from dpkit.policy.samplers import sampler_names     # imports torch: only when a sampler is named
    return sampler_names()


MAX_EPISODES = 10**7        # per evaluation: more is a typo


@dataclass
class EvalConfig:
    """Evaluate policies in closed loop over seeded episodes."""

    checkpoints: list[str] = field(default_factory=list)     # CKPT or CKPT@K
    remote: list[str] = field(default_factory=list)          # HOST:PORT of policy servers (dpkit serve)
    remote_timeout_s: float = TIMEOUT_S                       # wait for each reply of a policy server
    out: str = ""
    episodes: int = 100
    steps: list[int] = field(default_factory=list)     # denoising steps; several: one entry each
    # denoising sampler by name, replacing the checkpoint's: ddim | ddim_grid | ddim_leading | ddpm | ddpm_trailing |
    # dpmsolver | consistency; empty: the checkpoint's own
    sampler: str = ""
    # chunks sampled per policy call, the medoid executed (DiffusionPolicy.set_samples); 1: plain sampling
    samples: int = 1
    # episode i starts from episode_seed(seed, i); dpkit record's default seed is 0, so the default
    # here is another: the same seed would start episodes where demonstrations started
    # (dpkit.eval.heldout, docs/evaluation.md "Held-out starts")
    seed: int = 1000
    workers: int = 1
    group: int = 8
    variant: str = "checkpoint"     # the checkpoint's env, or push | time-critical
    vary: list[str] = field(default_factory=list)   # per-episode variations (docs/generalisation.md)
    latency: str = ""               # override: none | measured | fixed | profile
    fixed_latency_s: float = 0.0
    latency_profile: str = ""       # with latency profile: a shipped name (rtx3080-seed) or a profile JSON
    env_overrides: dict[str, Any] = field(default_factory=dict)
    gym: GymConfig = field(default_factory=GymConfig)   # any gymnasium env (--env-id), docs/generic-envs.md
    names: list[str] = field(default_factory=list)
    trajectories: bool = True
    progress: bool = True
    threads: int = 1                # torch threads per worker (results depend on it, not on workers)
    # where each worker's network runs: auto (a CUDA GPU, else MPS, else the CPU) | cpu | cuda[:N] | mps;
    # the seeded noise is drawn on the CPU, so episodes differ across devices only by float rounding
    device: str = "auto"
    # on: the workers run only their envs and send their observations to one copy of the policy
    # in this process (a policy server on a local port, docs/policy-server.md) that answers the
    # workers' waiting calls in one batched call, waiting up to gather_ms for them; auto: on
    # when the network runs on a GPU and there are workers (the envs on the CPU cores, the
    # network on the GPU); off: each worker its own copy
    shared_policy: str = "auto"
    gather_ms: float = 2.0
    # the network's passes: fp32 | bf16 | fp16 (torch.autocast on the device; its effect on
    # success in docs/engines.md, measured, not assumed)
    precision: str = "fp32"
    engine: str = "eager"           # eager | compile (torch.compile; docs/engines.md)
    action_steps: int = 0           # executed actions per chunk; 0: the policy's own (8)
    # how a chunk meets the clock: sync (hold while thinking) | async (keep moving, skip stale
    # actions) | rtc (async, the next chunk inpainted on the committed actions): docs/realtime.md
    execution: str = "sync"
    # async/rtc with relative EE actions: correct each new chunk's first fresh action by what
    # it planned for the steps of the call minus what the robot executed (docs/realtime.md)
    reanchor: bool = True
    # reanchor: spread a correction longer than the env's largest step over the next fresh
    # actions instead of letting the env clip it (docs/realtime.md; the default since stop 41,
    # false: the correction on the first fresh action alone, as up to stop 40)
    seam_spread: bool = True
    # rtc: the finished chunk as the network made it (none), its committed positions set to
    # the executed actions (committed: dpkit up to stop 38), or blended by weight (all)
    rtc_finish: str = "none"
    plots: bool = True
    # Videos (dpkit.eval.video): the first N episodes of each policy, or with videos_of
    # "failures" its first N failures, to OUT/<policy>/videos/episode-XXXX.mp4 (+ .png poster).
    videos: int = 0
    videos_of: str = "first"        # first | failures
    video_size: int = 256           # pixels (square, even)
    video_every: int = 1            # a frame every N control steps (and the last); 2 halves the render time
    # Fault injection for tests: the worker running this episode exits once (its marker
    # file OUT/crash-injected says it did), so the crash handling can be checked;
    # -1: off. Only with --workers >= 1 (a crash in this process would end the eval).
    crash_episode: int = -1

    def validate(self) -> None:
        if not self.checkpoints and not self.remote:
            raise DpkitError("eval needs at least one checkpoint or --remote HOST:PORT")
        for address in self.remote:
            parse_address(address)      # a malformed address fails here, in one line
        if self.remote and self.sampler:
            raise DpkitError("--sampler applies to checkpoints, not to --remote policies "
                             "(start dpkit serve with --sampler)")
        if self.remote_timeout_s <= 0:
            raise DpkitError("remote_timeout_s must be positive")
        if not self.out:
            raise DpkitError("eval needs --out DIR")
        if self.episodes < 1 or self.group < 1 or self.workers < 0:
            raise DpkitError("episodes and group must be positive, workers non-negative")
        if self.episodes > MAX_EPISODES:
            raise DpkitError(f"--episodes {self.episodes} is more than one evaluation takes ({MAX_EPISODES:,})")
        check_workers(self.workers, "--workers")
        check_seed(self.seed, "--seed")
        if self.threads < 0 or self.action_steps < 0 or self.fixed_latency_s < 0:
            raise DpkitError("threads, action_steps and fixed_latency_s must be 0 or more")
        if self.variant not in VARIANTS:
            raise DpkitError(f"unknown env '{self.variant}' (known: {', '.join(VARIANTS)})")
        if self.latency not in ("", "none", "measured", "fixed", "profile"):
            raise DpkitError(f"unknown latency mode '{self.latency}'")
        if self.latency == "profile" or self.latency_profile:
            from dpkit.eval.latency import load_profile
            load_profile(self.latency_profile or "rtx3080-seed")      # a bad name or file fails here, in one line
        if any(k < 1 for k in self.steps):
            raise DpkitError("steps must be positive")
        from dpkit.policy.base import EXECUTIONS, MAX_SAMPLES, resolve_device
        if self.remote and self.samples != 1:
            raise DpkitError("--samples applies to checkpoints, not to --remote policies")
        if not 1 <= self.samples <= MAX_SAMPLES:
            raise DpkitError(f"--samples must be in 1..{MAX_SAMPLES}, got {self.samples}")
        resolve_device(self.device)            # a bad name or a missing GPU fails here, in one line
        from dpkit.policy.base import check_engine, check_precision
        self.precision = check_precision(self.precision)
        self.engine = check_engine(self.engine)
        if self.shared_policy not in ("auto", "on", "off"):
            raise DpkitError(f"shared_policy must be auto, on or off, got '{self.shared_policy}'")
        if self.shared_policy == "on" and self.execution == "rtc":
            raise DpkitError("--shared_policy on cannot run --execution rtc: a served policy takes no guidance")
        if not 0 <= self.gather_ms <= 1000:
            raise DpkitError(f"gather_ms must be in 0..1000, got {self.gather_ms}")
        from dpkit.policy.guidance import Guide
        if self.execution not in EXECUTIONS:
            raise DpkitError(f"unknown execution '{self.execution}' (known: {', '.join(EXECUTIONS)})")
        if self.rtc_finish not in Guide.FINISHES:
            raise DpkitError(f"unknown rtc_finish '{self.rtc_finish}' (known: {', '.join(Guide.FINISHES)})")
        from dpkit.eval.video import check_options
        check_options(self.videos, self.videos_of, self.video_size, self.video_every)
        if self.crash_episode < -1:
            raise DpkitError(f"crash_episode must be an episode index or -1 (off), got {self.crash_episode}")
        if self.sampler and self.sampler not in known_samplers():
            raise DpkitError(f"unknown sampler '{self.sampler}' (known: {', '.join(known_samplers())})")
        self.vary = list(self.vary)
        parse_vary(self.vary)           # a bad spec fails here, in one line


@dataclass
class Entry:
    """One evaluated policy: a checkpoint (or a policy server's ``tcp://HOST:PORT``) at a
    number of steps."""

    name: str
    checkpoint: str
    steps: int | None
    meta: dict
    fingerprint: str = ""       # what resume keys on; empty: the checkpoint's content
    served: dict = field(default_factory=dict)     # a policy server's description (its hello), else empty


def env_config_for(cfg: EvalConfig, meta: dict) -> PushCubeConfig | GymConfig:
    from dpkit.eval.gym_rollout import gym_config_for, wants_gym
    if wants_gym(cfg.gym, meta):
        if cfg.execution != "sync":
            raise DpkitError(f"--execution {cfg.execution} runs in the push-cube env only (gymnasium envs: sync)")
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
    if cfg.latency_profile:
        base["latency_profile"] = cfg.latency_profile
    base["vary"] = list(cfg.vary)       # the evaluation's own, never the training data's
    base.update(cfg.env_overrides)
    images = [k for k in IMAGE_KEYS if k in meta["policy_config"]["obs"]]
    base["obs"] = ["state"] + images
    env = from_dict(PushCubeConfig, base)
    if env.action_mode != meta.get("action_mode", env.action_mode):
        raise DpkitError(f"policy was trained with '{meta.get('action_mode')}' actions, env uses '{env.action_mode}'")
    return env


def make_entries(cfg: EvalConfig) -> list[Entry]:
    from dpkit.factory import load_policy
    entries, seen = [], set()
    steps_list = cfg.steps or [None]
    k = 0

    def add(stem: str, steps_of, make) -> None:
        nonlocal k
        for steps in steps_of:
            if k < len(cfg.names):
                name = cfg.names[k]
            else:
                name = stem + (f"-k{steps}" if steps else "")
            name = re.sub(r"[^A-Za-z0-9_.@+-]", "_", name)
            base, j = name, 2
            while name in seen:
                name, j = f"{base}-{j}", j + 1
            seen.add(name)
            entries.append(make(name, steps))
            k += 1

    for ckpt in seed_runs_of(cfg.checkpoints):      # a multi-seed training dir: each seed
        own_steps = None
        head, at, tail = ckpt.rpartition("@")       # CKPT@K: this checkpoint at K steps
        if at and tail.isdigit() and not Path(ckpt).exists():
            ckpt, own_steps = head, [int(tail)]
        meta = read_meta(ckpt)
        p = resolve(ckpt)
        load_policy(p, sampler=cfg.sampler).set_samples(cfg.samples)    # fail here, in one line, not in a worker
        add(policy_stem(p), own_steps or steps_list, lambda name, steps: Entry(name, str(p), steps, meta))
    for address in cfg.remote:
        served = remote_description(address, cfg.remote_timeout_s)
        host, port = parse_address(address)
        add(f"remote-{host}-{port}", steps_list,
            lambda name, steps: Entry(name, endpoint(address), steps, served["meta"],
                                      remote_fingerprint(served), served))
    return entries


def remote_description(address: str, timeout_s: float = TIMEOUT_S) -> dict:
    """A policy server's description of its policy (the ``policy`` of its hello reply):
    the checkpoint's JSON as ``meta``, its fingerprint, the interface."""
    from dpkit.serve.remote import Client
    client = Client(address, timeout_s)
    try:
        hello = client.hello()
    finally:
        client.close()
    served = dict(hello["policy"])
    if not isinstance(served.get("meta"), dict):
        raise DpkitError(f"policy server at {client.address} does not send its checkpoint's JSON (meta)")
    served.update(address=client.address, protocol=hello.get("protocol"), dpkit=hello.get("dpkit"))
    return served


def remote_fingerprint(served: dict) -> str:
    """What resume keys on for a served policy: the checkpoint fingerprint the server
    reports; a server that reports none gives a new one each time (its earlier
    episodes are run again, never trusted)."""
    import uuid
    fp = served.get("checkpoint_fingerprint")
    return str(fp) if fp else f"unknown-{uuid.uuid4().hex[:8]}"
