"""The one policy interface every dpkit policy shares (teacher, students, adaptive).

``predict_chunk(obs_batch, steps)`` maps a batch of observation histories
(B, n_obs_steps, ...) to action chunks (B, horizon, action_dim). ``act(obs)`` runs the
closed loop of Chi et al.: keep the last ``n_obs_steps`` observations per env, and
when an env's action queue is empty predict a chunk and queue ``n_action_steps`` of
it, starting at the current step (index n_obs_steps - 1). Envs whose queues run
dry at the same step are predicted in one batched call.

How a chunk meets the clock (``execution``, docs/realtime.md):

``sync``
    the robot holds while the policy thinks: the first action of a new chunk waits
    for the call's latency (the seed's set-up).
``async``
    the next chunk is requested while the current one still runs: when an env has
    no more queued actions than the last call's delay in control steps. The robot
    goes on with its queued actions while the call takes its latency; the new chunk's
    actions for the steps that passed meanwhile are stale and skipped. Where the queue
    runs dry before the call is done, the robot holds for the rest of it.
``rtc``
    real-time chunking: as ``async``, and the new chunk is generated with the actions
    that will still be executed during the call held fixed and the rest of the old
    plan as a soft target (training-free inpainting, :mod:`dpkit.policy.guidance`).

``reanchor`` (async and rtc, relative EE actions only; the rollout sets it)
    a relative action moves the arm from wherever it is, so a new chunk's actions assume
    that its own actions for the steps of the call were executed; the robot executed the
    old chunk's instead. The first fresh action is corrected by the difference (what the
    new chunk planned for those steps minus what was executed), so the chunk's path goes on
    from the place it planned; without it the offset stays for the whole chunk (the seam
    that made ``async`` lose to ``sync``, docs/realtime.md). Under ``rtc`` it is computed
    the same way, from what the guided network made of the committed positions. With
    ``seam_limit`` (the rollout's ``seam_spread``: the env's largest step at speed 1, scaled
    by the speed an adaptive call chose, as the env scales it) a correction
    that would make the first action longer than the env lets a step be is spread over
    the next fresh actions instead of being clipped away (:func:`carry_seam`).
"""

from __future__ import annotations

import math
import time
from collections import deque
from typing import Callable

import numpy as np
import torch

from dpkit.config import DpkitError


EXECUTIONS = ("sync", "async", "rtc")
MAX_SAMPLES = 64                 # chunks per call at most (Policy.set_samples)


PRECISIONS = ("fp32", "bf16", "fp16")


def check_precision(name: str) -> str:
    """A precision name (fp32 | bf16 | fp16), or a one-line error."""
    name = str(name or "fp32").strip().lower()
    if name not in PRECISIONS:
        raise DpkitError(f"unknown precision '{name}' (known: {', '.join(PRECISIONS)})")
    return name


ENGINES = ("eager", "compile")


def check_engine(name: str) -> str:
    """An engine name (eager | compile), or a one-line error."""
    name = str(name or "eager").strip().lower()
    if name not in ENGINES:
        raise DpkitError(f"unknown engine '{name}' (known: {', '.join(ENGINES)}; an exported ONNX graph: "
                         f"dpkit export-policy, then evaluate its folder)")
    return name


def autocast(device: torch.device, precision: str):
    """The context the network's pass runs in: nothing at fp32, else ``torch.autocast`` on
    the device's type at bfloat16 or float16 (the sampler's arithmetic stays float32)."""
    import contextlib
    if precision == "fp32":
        return contextlib.nullcontext()
    return torch.autocast(device_type=device.type, dtype=torch.bfloat16 if precision == "bf16" else torch.float16)


def place(policy: "Policy", device: str = "auto", precision: str = "fp32", engine: str = "eager",
          samples: int = 1) -> "Policy":
    """``policy`` with its network on ``device`` at ``precision`` through ``engine`` (and
    ``samples`` chunks per call, the medoid kept: :meth:`Policy.set_samples`). ``auto``
    is the best this policy can use: a kind without the chosen device's path (an exported
    graph without ONNX Runtime's CUDA provider) stays on the CPU; a device named outright is
    its one-line error."""
    dev = resolve_device(device)
    if dev.type != "cpu":
        try:
            policy = policy.to(dev)
        except DpkitError:
            if str(device or "auto").strip().lower() != "auto":
                raise
    if precision != "fp32":
        policy = policy.set_precision(precision)
    if engine != "eager":
        policy = policy.set_engine(engine)
    if int(samples) != 1:
        policy = policy.set_samples(samples)
    return policy


def resolve_device(name: str = "auto") -> torch.device:
    """``auto``: the first CUDA GPU, else Apple's MPS, else the CPU; ``cpu``, ``cuda``,
    ``cuda:N`` or ``mps`` as asked, with a one-line error where this machine has none."""
    name = str(name or "auto").strip().lower()
    if name == "auto":
        if torch.cuda.is_available():
            return torch.device("cuda")
        mps = getattr(torch.backends, "mps", None)
        return torch.device("mps" if mps is not None and mps.is_available() else "cpu")
    try:
        dev = torch.device(name)
    except (RuntimeError, ValueError):
        raise DpkitError(f"unknown device '{name}' (known: auto, cpu, cuda, cuda:N, mps)") from None
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            raise DpkitError(f"device '{name}': this machine has no CUDA GPU (torch {torch.__version__})")
        if dev.index is not None and dev.index >= torch.cuda.device_count():
            raise DpkitError(f"device '{name}': this machine has {torch.cuda.device_count()} CUDA GPU(s)")
    elif dev.type == "mps":
        mps = getattr(torch.backends, "mps", None)
        if mps is None or not mps.is_available():
            raise DpkitError(f"device '{name}': MPS is not available here")
    elif dev.type != "cpu":
        raise DpkitError(f"unknown device '{name}' (known: auto, cpu, cuda, cuda:N, mps)")
    return dev


def corrects_seam(reanchor: bool, execution: str, action_mode: str | None) -> bool:
    """Whether ``reanchor`` acts: only off-sync (async, rtc) and with relative EE actions."""
    return bool(reanchor) and execution != "sync" and action_mode == "ee_rel"


def carry_seam(acts: list, correction: np.ndarray, limit: float | None) -> None:
    """Add the seam ``correction`` to the fresh actions ``acts`` (in place). Without a
    ``limit`` all of it goes to the first; with one (the env's largest step, which clips
    each action's norm) each action takes what fits and the rest carries to the next, so
    the arm still ends where the chunk planned rather than losing the clipped part."""
    if limit is None:
        acts[0] = acts[0] + correction
        return
    for j, act in enumerate(acts):
        a = act + correction
        norm = float(np.linalg.norm(a))
        if norm <= limit or j == len(acts) - 1:
            acts[j] = a
            return
        acts[j] = a * (limit / norm)
        correction = a - acts[j]


class Policy:
    n_obs_steps: int = 2
    horizon: int = 16
    n_action_steps: int = 8
    action_dim: int = 2
    default_steps: int = 10
    obs_keys: tuple[str, ...] = ()
    image_keys: tuple[str, ...] = ()
    execution: str = "sync"          # sync | async | rtc (see the module docstring)
    control_dt: float = 0.05         # seconds per env step (the rollout sets it from the env)
    supports_guidance: bool = False  # predict_chunk takes guide= (rtc); others run rtc as async
    reanchor: bool = False           # correct the seam of relative actions (module docstring)
    rtc_finish: str = "none"         # the finished chunk under rtc: dpkit.policy.guidance.Guide
    seam_limit: float | None = None  # reanchor: carry what a step's limit would clip onward (at speed 1)

    def to(self, device) -> "Policy":
        """Run on ``device``; a policy kind that has no device path runs on the CPU only."""
        if torch.device(device).type != "cpu":
            raise DpkitError(f"a {type(self).__name__} runs on the CPU only (asked for {device})")
        return self

    precision = "fp32"
    engine = "eager"

    def set_engine(self, name: str) -> "Policy":
        """Run the network through ``name`` (eager | compile); a policy kind without a
        compiled path runs eagerly only (an exported graph is its own kind: ``dpkit
        export-policy``)."""
        if check_engine(name) != "eager":
            raise DpkitError(f"a {type(self).__name__} runs eagerly only (asked for engine {name})")
        return self

    def set_precision(self, name: str) -> "Policy":
        """Run the network at ``name`` (fp32 | bf16 | fp16); a policy kind without a
        mixed-precision path runs at fp32 only."""
        if check_precision(name) != "fp32":
            raise DpkitError(f"a {type(self).__name__} runs at fp32 only (asked for {name})")
        return self

    samples = 1

    def set_samples(self, n: int) -> "Policy":
        """Sample ``n`` chunks per call and keep the medoid; a policy kind without that
        path samples one only."""
        if int(n) != 1:
            raise DpkitError(f"a {type(self).__name__} samples one chunk per call (asked for {n})")
        return self

    # ------------------------------------------------------------ to implement
    def predict_chunk(self, obs_batch: dict[str, np.ndarray], steps: int | None = None,
                      generators: list[torch.Generator] | None = None) -> np.ndarray:
        raise NotImplementedError

    # ------------------------------------------------------------ closed loop
    def reset(self, n_envs: int = 1, seeds: list[int] | None = None) -> None:
        self._hist = [deque(maxlen=self.n_obs_steps) for _ in range(n_envs)]
        self._queue: list[deque] = [deque() for _ in range(n_envs)]
        self._gens = [torch.Generator().manual_seed(int(s)) for s in (seeds or range(n_envs))]
        self._waits: list[deque] = [deque() for _ in range(n_envs)]   # seconds to hold before each queued action
        self._plan: list[list] = [[] for _ in range(n_envs)]         # the last chunk's actions beyond the queue
        self._delay = [0] * n_envs                                   # the last call's delay in control steps
        self.last_calls: list[dict] = []
        self.waits: dict[int, float] = {}

    def reset_env(self, i: int, seed: int) -> None:
        """Start a new episode in slot ``i`` (noise seeded by the episode's seed)."""
        self._hist[i].clear()
        self._queue[i].clear()
        self._waits[i].clear()
        self._plan[i] = []
        self._delay[i] = 0
        self._gens[i] = torch.Generator().manual_seed(int(seed) % (2 ** 63))

    def frames_needed(self, i: int) -> bool:
        """Whether the observation after the next env step will be used by a prediction,
        i.e. whether the env must render images for it."""
        return len(self._queue[i]) <= self._trigger(i) + self.n_obs_steps - 1

    def _trigger(self, i: int) -> int:
        """Queued actions at or below which env ``i`` asks for its next chunk."""
        return 0 if self.execution == "sync" else self._delay[i]

    def _history(self, i: int) -> dict[str, np.ndarray]:
        frames = list(self._hist[i])
        out = {}
        for key in self.obs_keys:
            seq = [f.get(key) for f in frames]
            if key in self.image_keys:
                # A frame rendered without images borrows the nearest later one.
                for j in range(len(seq) - 2, -1, -1):
                    if seq[j] is None:
                        seq[j] = seq[j + 1]
            out[key] = np.stack(seq)
        return out

    def act(self, obs: dict[str, np.ndarray], active: list[int] | None = None,
            steps: int | None = None, latency: Callable[[dict], float] | None = None) -> np.ndarray:
        """One action per env. ``obs`` holds (B, ...) arrays for the envs in ``active``
        (default: all slots, in order). ``latency(call)`` gives the simulated seconds a
        call costs (``call``: ``latency_s`` measured, ``batch``, ``nfe``, ``steps``;
        None: calls cost nothing). After the call, ``self.waits[i]`` holds the seconds
        env ``i`` must hold before it executes its action (sync: a new chunk's first
        action waits for the call; async: only where the queue ran dry)."""
        active = list(range(len(self._hist))) if active is None else list(active)
        for row, i in enumerate(active):
            frame = {k: np.asarray(v[row]) for k, v in obs.items() if v is not None}
            if not self._hist[i]:
                for _ in range(self.n_obs_steps):
                    self._hist[i].append(frame)
            else:
                self._hist[i].append(frame)
        need = [i for i in active if len(self._queue[i]) <= self._trigger(i)]
        self.last_calls = []
        if need:
            batch = {}
            hists = [self._history(i) for i in need]
            for key in self.obs_keys:
                batch[key] = np.stack([h[key] for h in hists])
            kwargs = {}
            guided = self.execution == "rtc" and self.supports_guidance
            if guided:
                kwargs["guide"] = self._guide(need)
            t0 = time.perf_counter()
            chunk = self.predict_chunk(batch, steps=steps, generators=[self._gens[i] for i in need], **kwargs)
            measured = time.perf_counter() - t0
            # Per-env facts of the call: scalars apply to every env, sequences hold one value per row.
            info = getattr(self, "last_info", {})
            rows = [{k: (v[r] if isinstance(v, (list, tuple, np.ndarray)) else v) for k, v in info.items()}
                    for r in range(len(need))]
            for row, i in enumerate(need):
                sim = float(latency({"latency_s": measured, "batch": len(need), **rows[row]})) if latency else 0.0
                rows[row]["sim_latency_s"] = sim
                rows[row]["wait_s"] = self._refill(i, chunk[row], sim, float(rows[row].get("speed", 1.0)))
            self.last_calls.append({"envs": need, "latency_s": measured, "batch": len(need), "rows": rows,
                                    "guided": guided})
        self.waits = {}
        out = []
        for i in active:
            wait = self._waits[i].popleft()
            if wait > 0:
                self.waits[i] = wait
            out.append(self._queue[i].popleft())
        return np.stack(out)

    def _refill(self, i: int, chunk: np.ndarray, seconds: float, speed: float = 1.0) -> float:
        """Queue env ``i``'s actions from a new ``chunk`` that took ``seconds``; returns
        the seconds the env holds before the chunk's first queued action. ``speed``: the
        call's speed (adaptive policies scale the env's step limit by it from this call on)."""
        start = self.n_obs_steps - 1
        if self.execution == "sync":
            acts = list(chunk[start:start + self.n_action_steps])
            self._queue[i].extend(acts)
            self._waits[i].extend([seconds] + [0.0] * (len(acts) - 1))
            self._plan[i] = list(chunk[start + self.n_action_steps:])
            return seconds
        old, old_waits = list(self._queue[i]), list(self._waits[i])
        delay = math.ceil(seconds / self.control_dt - 1e-9) if seconds > 0 else 0
        keep = min(delay, len(old))                   # executed while the call runs
        wait = max(0.0, seconds - len(old) * self.control_dt) if delay > len(old) else 0.0
        first = min(start + keep, len(chunk) - 1)     # the new chunk's first fresh action
        last = min(len(chunk), max(start + self.n_action_steps, first + delay + 1))
        acts = list(chunk[first:last])
        if self.reanchor and keep:     # the new chunk planned chunk[start:first]; old[:keep] ran instead
            limit = None if self.seam_limit is None else self.seam_limit * speed
            carry_seam(acts, np.sum(chunk[start:first], axis=0) - np.sum(old[:keep], axis=0), limit)
        self._queue[i] = deque(old[:keep] + acts)
        self._waits[i] = deque(old_waits[:keep] + [wait] + [0.0] * (len(acts) - 1))
        self._plan[i] = list(chunk[last:])
        self._delay[i] = min(delay, self.horizon - start - 1)
        return wait

    def _guide(self, need: list[int]) -> dict:
        """RTC targets of a call: for each env, the actions it will still execute while
        the call runs (weight 1) and the rest of its old plan (weights falling to 0),
        at their places in the new chunk."""
        start = self.n_obs_steps - 1
        targets = np.full((len(need), self.horizon, self.action_dim), np.nan, dtype=np.float32)
        weights = np.zeros((len(need), self.horizon), dtype=np.float32)
        for row, i in enumerate(need):
            old = list(self._queue[i]) + list(self._plan[i])
            fixed = min(self._delay[i], len(self._queue[i]))
            n = min(len(old), self.horizon - start)
            for j in range(n):
                targets[row, start + j] = old[j]
                if j < fixed:
                    weights[row, start + j] = 1.0
                else:                   # Black et al. (2025): exponential decay over the overlap
                    c = (n - j) / max(1, n - fixed + 1)
                    weights[row, start + j] = c * (math.exp(c) - 1) / (math.e - 1)
        return {"targets": targets, "weights": weights, "finish": self.rtc_finish}
