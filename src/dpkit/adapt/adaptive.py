"""Adaptive inference: more denoising steps and a slower robot where it is critical.

``AdaptivePolicy`` wraps any policy of the common interface. For each env whose
chunk is due it computes a criticality c in [0, 1] and samples with

    K(c) = round(base_steps + (max_steps - base_steps) * c)
    speed(c) = 1 - (1 - min_speed) * c          (scales the env's EE step limit)

Two sources of c:

* ``coverage`` (docs/adaptive.md): distance of the current (cube, EE) state to
  the demonstrated states, from a :class:`CriticalityEstimator` fitted on the
  training store;
* ``confidence`` (the seed's potential 3b): disagreement of ``probes`` cheap
  samples (1-step, from the wrapped policy or a student), normalised by
  ``disagreement_scale`` (metres of mean action difference for c = 1).

Every call's c, K and speed are logged per env (``call_log`` in the evaluation's
episodes.jsonl), and the network evaluations per chunk are counted, so adaptive and
fixed-K inference can be compared at equal mean compute.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dpkit.policy.base import Policy


@dataclass
class AdaptiveConfig:
    source: str = "coverage"         # coverage | confidence
    base_steps: int = 1
    max_steps: int = 4
    min_speed: float = 1.0           # 1.0: speed is not adapted
    probes: int = 2                  # confidence: cheap samples drawn
    probe_steps: int = 1
    disagreement_scale: float = 0.02


class AdaptivePolicy(Policy):
    def __init__(self, base: Policy, cfg: AdaptiveConfig, estimator=None, prober: Policy | None = None):
        self.base = base
        self.cfg = cfg
        self.estimator = estimator
        self.prober = prober or base
        for name in ("n_obs_steps", "horizon", "n_action_steps", "action_dim", "obs_keys", "image_keys"):
            setattr(self, name, getattr(base, name))
        self.default_steps = cfg.base_steps
        self.meta = dict(getattr(base, "meta", {}))
        self.last_info: dict = {}
        self.reset()

    def to(self, device) -> "AdaptivePolicy":
        """Its base (and prober) policy on ``device``."""
        same = self.prober is self.base
        self.base = self.base.to(device)
        self.prober = self.base if same else self.prober.to(device)
        return self

    def _networks(self) -> list[Policy]:
        """The base and, where it is another policy, the prober."""
        return [self.base] if self.prober is self.base else [self.base, self.prober]

    def set_precision(self, name: str) -> "AdaptivePolicy":
        for p in self._networks():
            p.set_precision(name)
        return self

    def set_engine(self, name: str) -> "AdaptivePolicy":
        for p in self._networks():
            p.set_engine(name)
        return self

    def criticality(self, obs_batch: dict[str, np.ndarray], generators=None) -> tuple[np.ndarray, int]:
        """Per-row criticality and the network evaluations it cost."""
        if self.cfg.source == "coverage":
            cube = np.asarray(obs_batch["cube_pose"])[:, -1, :2]
            ee = np.asarray(obs_batch["ee_pos"])[:, -1, :2]
            return self.estimator(cube, ee), 0
        samples = []
        for _ in range(self.cfg.probes):
            samples.append(self.prober.predict_chunk(obs_batch, steps=self.cfg.probe_steps, generators=generators))
        s = np.stack(samples)                         # (P, B, T, A)
        start = self.n_obs_steps - 1
        s = s[:, :, start:start + self.n_action_steps]
        spread = np.abs(s - s.mean(axis=0, keepdims=True)).mean(axis=(0, 2, 3))
        nfe = self.cfg.probes * self.prober.nfe(self.cfg.probe_steps)
        return np.clip(spread / self.cfg.disagreement_scale, 0.0, 1.0), nfe

    def steps_for(self, c: np.ndarray) -> np.ndarray:
        k = self.cfg.base_steps + (self.cfg.max_steps - self.cfg.base_steps) * np.asarray(c)
        return np.rint(k).astype(int)

    def predict_chunk(self, obs_batch, steps=None, generators=None):
        c, probe_nfe = self.criticality(obs_batch, generators)
        ks = self.steps_for(c)
        b = len(ks)
        out = np.zeros((b, self.horizon, self.action_dim), dtype=np.float32)
        for k in np.unique(ks):
            rows = np.nonzero(ks == k)[0]
            sub = {key: np.asarray(v)[rows] for key, v in obs_batch.items()}
            gens = [generators[r] for r in rows] if generators is not None else None
            out[rows] = self.base.predict_chunk(sub, steps=int(k), generators=gens)
        speed = 1.0 - (1.0 - self.cfg.min_speed) * c
        self.last_info = {"criticality": c.tolist(), "steps": ks.tolist(), "speed": speed.tolist(),
                          "nfe": [int(self.base.nfe(int(k))) + probe_nfe for k in ks]}
        return out

    def nfe(self, steps: int) -> int:
        return self.base.nfe(steps)

    @property
    def parameters(self) -> int:
        return getattr(self.base, "parameters", 0)
