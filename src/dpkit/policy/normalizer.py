"""Min-max normalisation of states and actions to [-1, 1]; images [0, 255] -> [-1, 1].

The statistics are plain lists so they live in a checkpoint's JSON.
"""

from __future__ import annotations

import numpy as np
import torch

from dpkit.config import DpkitError


class Normalizer:
    def __init__(self, stats: dict[str, dict[str, list[float]]]):
        self.stats = stats
        self._t: dict[str, tuple[torch.Tensor, torch.Tensor]] = {}
        if not isinstance(stats, dict):
            raise DpkitError(f"normaliser statistics must be a mapping of key -> min/max, got {type(stats).__name__}")
        for key, s in stats.items():
            try:
                lo = np.asarray(s["min"], dtype=np.float32).reshape(-1)
                hi = np.asarray(s["max"], dtype=np.float32).reshape(-1)
            except (KeyError, TypeError, ValueError):
                raise DpkitError(f"normaliser of '{key}': needs lists of numbers 'min' and 'max'") from None
            if lo.shape != hi.shape:
                raise DpkitError(f"normaliser of '{key}': {lo.size} minima but {hi.size} maxima")
            if not (np.isfinite(lo).all() and np.isfinite(hi).all()):
                raise DpkitError(f"normaliser of '{key}': its minima or maxima hold NaN or inf")
            span = hi - lo
            # A constant dimension maps to 0 instead of dividing by zero.
            scale = np.where(span > 1e-8, 2.0 / np.maximum(span, 1e-8), 1.0).astype(np.float32)
            offset = np.where(span > 1e-8, -1.0 - lo * scale, -lo).astype(np.float32)
            self._t[key] = (torch.from_numpy(scale), torch.from_numpy(offset))

    @classmethod
    def fit(cls, arrays: dict[str, np.ndarray]) -> "Normalizer":
        stats = {}
        for key, a in arrays.items():
            a = np.asarray(a, dtype=np.float64).reshape(len(a), -1)
            stats[key] = {"min": a.min(axis=0).tolist(), "max": a.max(axis=0).tolist()}
        return cls(stats)

    def _stats(self, key: str, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(scale, offset) of ``key``; a length other than the data's last dimension is
        refused (it would broadcast silently: one value for every dimension)."""
        if key not in self._t:
            raise DpkitError(f"the normaliser has no statistics of '{key}' (it has {', '.join(self._t)})")
        scale, offset = self._t[key]
        if x.ndim == 0 or x.shape[-1] != scale.numel():
            got = x.shape[-1] if x.ndim else 0
            raise DpkitError(f"the normaliser of '{key}' has {scale.numel()} values per step but the data "
                             f"has {got}: the checkpoint was trained on other data")
        return scale, offset

    def normalize(self, key: str, x: torch.Tensor) -> torch.Tensor:
        scale, offset = self._stats(key, x)
        return x * scale.to(x) + offset.to(x)

    def unnormalize(self, key: str, x: torch.Tensor) -> torch.Tensor:
        scale, offset = self._stats(key, x)
        return (x - offset.to(x)) / scale.to(x)

    @staticmethod
    def images(x: torch.Tensor) -> torch.Tensor:
        """uint8 (..., H, W, C) -> float (..., C, H, W) in [-1, 1]."""
        x = x.to(torch.float32).movedim(-1, -3)
        return x * (2.0 / 255.0) - 1.0
