"""Write a new store without the worst-scoring episodes (docs/data-quality.md),
or without the episodes that start in a box of the start region (a store with a
gap in its coverage, to test what a policy does where it saw no demonstration).

The source store is opened read-only and never changed. The new store is built
in a temporary folder beside the target and renamed into place when complete, so
an interrupted filter leaves no half-written store under the target name.
"""

from __future__ import annotations

import math
import os
import re
import shutil
from pathlib import Path

import numpy as np

from dpkit.config import DpkitError, to_dict
from dpkit.data.quality.config import SCORES, QualityConfig
from dpkit.data.quality.scores import score_store
from dpkit.data.store import EpisodeStore

_PERCENT = re.compile(r"^\s*([0-9]*\.?[0-9]+)\s*%\s*$")


def parse_drop(text: str | float | int, n_episodes: int) -> int:
    """How many episodes ``--drop-worst`` asks to drop.

    ``"10%"``: a percentage of the episodes; ``"0.1"`` (a number below 1): a
    fraction; ``"10"`` (a whole number, 1 or more): that many episodes. A share is
    rounded to the nearest whole episode (halves up): 10 % of 199 is 20.
    """
    raw = str(text).strip()
    m = _PERCENT.match(raw)
    if m:
        share = float(m.group(1)) / 100.0
        if share > 1.0:
            raise DpkitError(f"--drop-worst {raw}: more than 100 %")
        return int(math.floor(share * n_episodes + 0.5))
    try:
        value = float(raw)
    except ValueError:
        raise DpkitError(f"--drop-worst '{raw}': expected a percentage (10%), a fraction (0.1) "
                         f"or a number of episodes (10)") from None
    if not math.isfinite(value) or value < 0:
        raise DpkitError(f"--drop-worst '{raw}': must be a non-negative amount")
    if value < 1.0:
        return int(math.floor(value * n_episodes + 0.5))
    if not value.is_integer():
        raise DpkitError(f"--drop-worst '{raw}': a number of episodes must be whole "
                         f"(write {raw}% for a percentage)")
    return int(value)


def worst(scores: np.ndarray, k: int) -> np.ndarray:
    """Indices of the ``k`` lowest scores; among equal scores the earlier episode goes first."""
    order = np.argsort(np.asarray(scores, dtype=np.float64), kind="stable")
    return np.sort(order[:k])


def inside_box(xy, box) -> np.ndarray:
    """Which (x, y) points lie in ``box`` = (x_min, x_max, y_min, y_max), edges included."""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    x0, x1, y0, y1 = (float(v) for v in box)
    return (xy[:, 0] >= x0) & (xy[:, 0] <= x1) & (xy[:, 1] >= y0) & (xy[:, 1] <= y1)


def starts_in_box(store: EpisodeStore, box) -> np.ndarray:
    """Indices of the episodes whose cube starts (first ``cube_pose`` x, y) inside
    ``box`` = (x_min, x_max, y_min, y_max), edges included."""
    x0, x1, y0, y1 = (float(v) for v in box)
    if not (x0 < x1 and y0 < y1):
        raise DpkitError(f"--drop-start-box {x0},{x1},{y0},{y1}: need x_min < x_max and y_min < y_max")
    if "cube_pose" not in store.keys:
        raise DpkitError("--drop-start-box needs a store with cube_pose")
    first = np.concatenate([[0], store.episode_ends[:-1]]).astype(int)
    start = store.load(["cube_pose"])["cube_pose"][first, :2]
    return np.nonzero(inside_box(start, box))[0].astype(int)


def filter_store(source: str | Path, out: str | Path, by: str, drop_worst: str,
                 cfg: QualityConfig | None = None, progress: bool = True, start_box=None) -> dict:
    """Copy ``source`` to ``out`` without the ``drop_worst`` episodes scoring lowest in
    ``by`` and (if ``start_box`` is given) without those starting inside it."""
    from tqdm import tqdm

    cfg = cfg or QualityConfig()
    if by not in SCORES:
        raise DpkitError(f"--by '{by}' is not one of {', '.join(SCORES)}")
    src_path, out_path = Path(source), Path(out)
    if out_path.exists():
        raise DpkitError(f"output {out_path} already exists (filter never overwrites)")
    if out_path.resolve() == src_path.resolve():
        raise DpkitError("--out must differ from the source store")
    src = EpisodeStore.open(src_path, mode="r")
    E = src.n_episodes
    if E == 0:
        raise DpkitError(f"store {src_path} has no episodes to filter")
    k = parse_drop(drop_worst, E) if drop_worst not in (None, "") else 0
    if k >= E:
        raise DpkitError(f"--drop-worst {drop_worst} would drop {k} of {E} episodes, leaving none")
    in_box = starts_in_box(src, start_box) if start_box is not None else np.zeros(0, dtype=int)
    result = score_store(src, cfg)
    scores = np.array([ep[by] for ep in result.episodes])
    dropped = np.union1d(worst(scores, k), in_box).astype(int)
    keep = np.setdiff1d(np.arange(E), dropped)
    if len(keep) == 0:
        raise DpkitError(f"the filter would drop all {E} episodes, leaving none")
    attrs = {k2: v for k2, v in src.attrs.items() if k2 not in ("schema_version", "format")}
    note = {"source": str(src_path.resolve()), "by": by, "drop_worst": str(drop_worst or ""),
            "start_box": [float(v) for v in start_box] if start_box is not None else None,
            "dropped_in_start_box": [int(i) for i in in_box],
            "source_episodes": E, "dropped": [int(i) for i in dropped], "kept": int(len(keep)),
            "dropped_scores": [float(scores[i]) for i in dropped],
            "kept_min_score": float(scores[keep].min()),
            "dataset_scores_before": result.dataset, "quality_config": to_dict(cfg)}
    attrs["filtered"] = list(attrs.get("filtered", [])) + [note]
    meta_names = [m for m in src.meta_keys if m != "episode_crc"]
    metas = {m: src.meta(m) for m in meta_names}
    tmp = out_path.with_name(f".{out_path.name}.tmp-{os.getpid()}")
    if tmp.exists():
        shutil.rmtree(tmp)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    try:
        dst = EpisodeStore.create(tmp, attrs)
        for i in tqdm(keep, desc="filter", unit="ep", disable=not progress):
            meta = {m: metas[m][i].item() for m in meta_names}
            meta["source_episode"] = int(i)
            dst.append_episode(src.episode(int(i)), meta)
        os.replace(tmp, out_path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return {"source": str(src_path), "out": str(out_path), "by": by, "episodes_before": E,
            "dropped": [int(i) for i in dropped], "dropped_in_start_box": [int(i) for i in in_box], "kept": int(len(keep)),
            "threshold": note["kept_min_score"], "scores_before": result.dataset}
