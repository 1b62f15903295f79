"""Criticality: how far the current situation lies from what the demonstrations covered.

The reference thesis's "derived potential" (docs/adaptive.md): near regions the demonstrations never
visited, act carefully. dpkit fits, from a store, the set of demonstrated states
s = (cube x, cube y, EE x - cube x, EE y - cube y) and scores a state by its distance
to the nearest demonstrated one (a KD-tree; ~20 us per query). The distance is
put on a 0-1 scale with the distribution of the same distance for demonstrated
states, measured against the *other* episodes (leave-one-episode-out): the median
of that distribution maps to 0, its 99th percentile to 1 (with floors of 1 cm and
1 cm + 3 cm, so dense data does not call millimetre gaps critical). A state as
close to the data as a typical demonstration is to the rest scores 0; one farther
than 99 % of them scores 1.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from dpkit.config import DpkitError

FILE = "criticality.json"
MIN_LOW, MIN_SPAN = 0.01, 0.03   # metres in feature space


def state_features(cube_xy: np.ndarray, ee_xy: np.ndarray, ee_weight: float) -> np.ndarray:
    cube_xy = np.asarray(cube_xy, dtype=np.float64).reshape(-1, 2)
    ee_xy = np.asarray(ee_xy, dtype=np.float64).reshape(-1, 2)
    return np.concatenate([cube_xy, ee_weight * (ee_xy - cube_xy)], axis=1)


class CriticalityEstimator:
    def __init__(self, points: np.ndarray, low: float, high: float, ee_weight: float):
        self.points = np.asarray(points, dtype=np.float64)
        self.low, self.high, self.ee_weight = float(low), float(high), float(ee_weight)
        self.tree = cKDTree(self.points)

    @classmethod
    def fit(cls, store, ee_weight: float = 0.5, max_points: int = 20000, seed: int = 0) -> "CriticalityEstimator":
        if store.n_episodes < 2:
            raise DpkitError("criticality needs a store with at least 2 episodes")
        cube = np.asarray(store.array("cube_pose")[: store.n_steps])[:, :2]
        ee = np.asarray(store.array("ee_pos")[: store.n_steps])
        feats = state_features(cube, ee, ee_weight)
        episode = np.repeat(np.arange(store.n_episodes), store.lengths())
        rng = np.random.default_rng(seed)
        keep = np.sort(rng.choice(len(feats), size=min(max_points, len(feats)), replace=False))
        points, ep = feats[keep], episode[keep]
        # Leave-one-episode-out nearest distances of a sample of demonstrated states.
        probe = rng.choice(len(points), size=min(2000, len(points)), replace=False)
        tree = cKDTree(points)
        dists = []
        for i in probe:
            d, j = tree.query(points[i], k=64)
            other = [dd for dd, jj in zip(np.atleast_1d(d), np.atleast_1d(j)) if jj < len(ep) and ep[jj] != ep[i]]
            dists.append(other[0] if other else float(np.atleast_1d(d)[-1]))
        dists = np.asarray(dists)
        # Floors keep dense data from calling millimetre gaps critical: within 1 cm of
        # a demonstration is covered, and c reaches 1 no sooner than 3 cm beyond that.
        low = max(float(np.percentile(dists, 50)), MIN_LOW)
        high = max(float(np.percentile(dists, 99)), low + MIN_SPAN)
        return cls(points, low, high, ee_weight)

    def __call__(self, cube_xy, ee_xy) -> np.ndarray:
        """Criticality in [0, 1] for each (cube, EE) pair."""
        d, _ = self.tree.query(state_features(cube_xy, ee_xy, self.ee_weight))
        return np.clip((d - self.low) / (self.high - self.low), 0.0, 1.0)

    def save(self, directory: str | Path) -> Path:
        path = Path(directory) / FILE
        path.write_text(json.dumps({"format": "dpkit-criticality", "low": self.low, "high": self.high,
                                    "ee_weight": self.ee_weight,
                                    "points": np.round(self.points, 5).tolist()}))
        return path

    @classmethod
    def load(cls, directory: str | Path) -> "CriticalityEstimator":
        path = Path(directory) / FILE
        try:
            doc = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise DpkitError(f"cannot read {path}: {exc}") from None
        if doc.get("format") != "dpkit-criticality":
            raise DpkitError(f"{path} is not a dpkit criticality file")
        return cls(np.asarray(doc["points"]), doc["low"], doc["high"], doc["ee_weight"])
