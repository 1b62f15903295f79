"""What the data-quality scores look at: 2-D paths per episode and the task's regions.

A path is one 2-D point per step in the table plane: ``ee`` (``data/ee_pos``, the end
effector), ``ee_target`` (``data/ee_target``, the commanded EE target, where the
recorder stores it) or ``cube`` (``data/cube_pose[:, :2]``). The regions (start
rectangle, target point, success radius) come from the store's ``env_config``
unless overridden. The scores themselves are in :mod:`dpkit.data.quality.scores`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from dpkit.config import DpkitError
from dpkit.data.quality.config import PATHS, RegionConfig


@dataclass
class Regions:
    """Resolved regions in metres."""

    start_x: tuple[float, float]
    start_y: tuple[float, float]
    target: tuple[float, float]
    success_radius: float
    belt_width: float
    source: str = "store"

    def as_dict(self) -> dict:
        return {"start_x": list(self.start_x), "start_y": list(self.start_y), "target": list(self.target),
                "success_radius": self.success_radius, "belt_width": self.belt_width, "source": self.source}


def resolve_regions(cfg: RegionConfig, env_config: dict | None) -> Regions:
    """Overrides first, then the store's env_config, then dpkit's task defaults."""
    from dpkit.envs.config import PushCubeConfig

    defaults = PushCubeConfig()
    env = env_config or {}
    parts, sources = {}, set()
    for name in ("start_x", "start_y", "target", "success_radius"):
        value = getattr(cfg, name)
        if value is not None:
            sources.add("override")
        elif name in env:
            value = env[name]
            sources.add("store")
        else:
            value = getattr(defaults, name)
            sources.add("default")
        parts[name] = value
    try:
        sx = (float(parts["start_x"][0]), float(parts["start_x"][1]))
        sy = (float(parts["start_y"][0]), float(parts["start_y"][1]))
        tg = (float(parts["target"][0]), float(parts["target"][1]))
        radius = float(parts["success_radius"])
    except (TypeError, ValueError, IndexError):
        raise DpkitError("the store's env_config has malformed start_x/start_y/target/success_radius") from None
    if sx[0] > sx[1] or sy[0] > sy[1]:
        raise DpkitError(f"start region {sx} x {sy} has a low bound above its high bound")
    return Regions(sx, sy, tg, radius, float(cfg.belt_width), "+".join(sorted(sources)))


# ---------------------------------------------------------------- trajectories
@dataclass
class Paths:
    """Episodes of 2-D points back to back, like a store's arrays."""

    points: np.ndarray     # (N, 2) float64
    ends: np.ndarray       # (E,) exclusive ends

    def __post_init__(self):
        self.points = np.asarray(self.points, dtype=np.float64).reshape(-1, 2)
        self.ends = np.asarray(self.ends, dtype=np.int64).reshape(-1)

    @classmethod
    def from_list(cls, episodes: list) -> "Paths":
        arrays = [np.asarray(e, dtype=np.float64).reshape(-1, 2) for e in episodes]
        if any(len(a) == 0 for a in arrays):
            raise DpkitError("an episode needs at least one point")
        points = np.concatenate(arrays) if arrays else np.zeros((0, 2))
        return cls(points, np.cumsum([len(a) for a in arrays]))

    @property
    def n_episodes(self) -> int:
        return len(self.ends)

    @property
    def lengths(self) -> np.ndarray:
        return np.diff(np.concatenate([[0], self.ends]))

    @property
    def episode_ids(self) -> np.ndarray:
        return np.repeat(np.arange(self.n_episodes), self.lengths)

    def split(self) -> list[np.ndarray]:
        return np.split(self.points, self.ends[:-1]) if self.n_episodes else []


def load_paths(store, names: list[str]) -> dict[str, Paths]:
    """The named paths (``ee``, ``ee_target``, ``cube``) of an open EpisodeStore."""
    out = {}
    for name in names:
        key = PATHS[name]
        if key not in store.keys:
            hint = {"cube": "score the EE path instead, e.g. --coverage.path ee --diversity.path ee "
                            "--error_handling.path ee",
                    "ee_target": "use --smoothness.path ee"}.get(name, "")
            raise DpkitError(f"store {store.path} has no data/{key}, needed for path '{name}'"
                             + (f"; {hint}" if hint else ""))
        arr = np.asarray(store.array(key)[: store.n_steps], dtype=np.float64)
        if arr.ndim != 2 or arr.shape[1] < 2:
            raise DpkitError(f"store {store.path}: data/{key} must have at least 2 columns (x, y)")
        out[name] = Paths(arr[:, :2], store.episode_ends)
    return out
