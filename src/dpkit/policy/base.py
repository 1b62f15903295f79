"""The one policy interface every dpkit policy shares (teacher, students, adaptive).

``predict_chunk(obs_batch, steps)`` maps a batch of observation histories
(B, n_obs_steps, ...) to action chunks (B, horizon, action_dim). ``act(obs)`` runs the
closed loop of Chi et al.: keep the last ``n_obs_steps`` observations per env, and
when an env's action queue is empty predict a chunk and queue ``n_action_steps`` of
it, starting at the current step (index n_obs_steps - 1). Envs whose queues run
dry at the same step are predicted in one batched call.
"""

from __future__ import annotations

import time
from collections import deque

import numpy as np
import torch


class Policy:
    n_obs_steps: int = 2
    horizon: int = 16
    n_action_steps: int = 8
    action_dim: int = 2
    default_steps: int = 10
    obs_keys: tuple[str, ...] = ()
    image_keys: tuple[str, ...] = ()

    # ------------------------------------------------------------ to implement
    def predict_chunk(self, obs_batch: dict[str, np.ndarray], steps: int | None = None,
                      generators: list[torch.Generator] | None = None) -> np.ndarray:
        raise NotImplementedError

    # ------------------------------------------------------------ closed loop
    def reset(self, n_envs: int = 1, seeds: list[int] | None = None) -> None:
        self._hist = [deque(maxlen=self.n_obs_steps) for _ in range(n_envs)]
        self._queue: list[deque] = [deque() for _ in range(n_envs)]
        self._gens = [torch.Generator().manual_seed(int(s)) for s in (seeds or range(n_envs))]
        self.last_calls: list[dict] = []

    def reset_env(self, i: int, seed: int) -> None:
        """Start a new episode in slot ``i`` (noise seeded by the episode's seed)."""
        self._hist[i].clear()
        self._queue[i].clear()
        self._gens[i] = torch.Generator().manual_seed(int(seed) % (2 ** 63))

    def frames_needed(self, i: int) -> bool:
        """Whether the observation after the next env step will be used by a prediction,
        i.e. whether the env must render images for it."""
        return len(self._queue[i]) <= self.n_obs_steps - 1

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
            steps: int | None = None) -> np.ndarray:
        """One action per env. ``obs`` holds (B, ...) arrays for the envs in ``active``
        (default: all slots, in order)."""
        active = list(range(len(self._hist))) if active is None else list(active)
        for row, i in enumerate(active):
            frame = {k: np.asarray(v[row]) for k, v in obs.items() if v is not None}
            if not self._hist[i]:
                for _ in range(self.n_obs_steps):
                    self._hist[i].append(frame)
            else:
                self._hist[i].append(frame)
        need = [i for i in active if not self._queue[i]]
        self.last_calls = []
        if need:
            batch = {}
            hists = [self._history(i) for i in need]
            for key in self.obs_keys:
                batch[key] = np.stack([h[key] for h in hists])
            t0 = time.perf_counter()
            chunk = self.predict_chunk(batch, steps=steps, generators=[self._gens[i] for i in need])
            latency = time.perf_counter() - t0
            start = self.n_obs_steps - 1
            for row, i in enumerate(need):
                self._queue[i].extend(chunk[row, start:start + self.n_action_steps])
            # Per-env facts of the call: scalars apply to every env, sequences hold one value per row.
            info = getattr(self, "last_info", {})
            rows = [{k: (v[r] if isinstance(v, (list, tuple, np.ndarray)) else v) for k, v in info.items()}
                    for r in range(len(need))]
            self.last_calls.append({"envs": need, "latency_s": latency, "batch": len(need), "rows": rows})
        return np.stack([self._queue[i].popleft() for i in active])
