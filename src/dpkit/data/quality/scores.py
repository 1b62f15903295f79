"""Data-quality scores of demonstration stores (docs/data-quality.md).

Four scores, each on a 0-100 scale, per episode and per dataset. All of them work
on 2-D paths in the table plane; which path a score looks at is configurable
(``path``): ``ee`` (``data/ee_pos``, the end effector), ``ee_target``
(``data/ee_target``, the commanded EE target, where the recorder stores it) or
``cube`` (``data/cube_pose[:, :2]``). The regions (start rectangle, target point,
success radius) come from the store's ``env_config`` unless overridden.

Let an episode be the points ``p_0 .. p_{T-1}`` (metres), steps ``s_i = p_{i+1} - p_i``
and step lengths ``d_i = |s_i|``.

Smoothness (default path ``ee``)
    ``CV = std(d) / mean(d)`` over all T-1 steps, pauses (``d_i = 0``) included,
    population standard deviation. Evenness ``E = 1 / (1 + CV)``.
    Turns are measured between successive *moving* steps (``d_i > min_step``; a
    pause between two motions is skipped, so overshoot-pause-return still counts):
    ``cos θ_k = u_k · u_{k+1}`` with unit vectors ``u``; turn cost
    ``c_k = (1 - cos θ_k) / 2`` (0 straight on, 0.5 at a right angle, 1 for a full
    turn-back). Penalty ``P = exp(-turn_penalty * Σ_k c_k)``.
    ``smoothness = 100 * E * P``. A gentle curve split into many small turns costs
    almost nothing (``c ≈ θ²/4``); sharp corners and turn-backs cost a lot.
    Turns sharper than ``turn_angle_deg`` are also counted as ``turn_backs``
    (reported, not used in the score). An episode that does not move
    (``mean(d) <= min_step``, single-point episodes included) scores 0 and is
    flagged ``static``. Dataset value: mean of the episode scores.

Coverage (default path ``cube``)
    Grid points ``g`` over the start rectangle: ``n_x = round(width / grid_spacing) + 1``
    points evenly from ``x_lo`` to ``x_hi`` (the centre when ``n_x = 1``), the same in y.
    Density ``ρ_g = Σ_t exp(-|p_t - g|² / (2 σ²))`` over the points of the episode
    (per-episode value) or of all episodes (dataset value), ``σ = kernel_sigma``.
    ``coverage = 100 * mean_g (1 - exp(-ρ_g / saturation))``: a grid point with
    ``saturation`` points' worth of kernel weight nearby counts as 63 % covered.

Diversity (default path ``cube``)
    Each path is resampled to ``points`` points at equal arc-length fractions
    (linear interpolation; a path that does not move is its first point repeated).
    Distance of two episodes: the mean over k of ``|a_k - b_k|``. The dataset's
    mean distance ``D`` is the mean over all pairs i < j; an episode's own value is
    its mean distance to all other episodes. Reference ``D_ref``: the mean distance
    of two independent uniform points in the start rectangle (closed form, see
    :func:`mean_distance_in_rectangle`) unless ``reference`` is given.
    ``diversity = 100 * min(1, D / D_ref)``. One episode: no pairs, diversity 0.

Error handling (default path ``cube``)
    The start belt holds the points outside the start rectangle within
    ``belt_width`` of it (``0 < dist <= w``; the outline is the rectangle dilated by
    ``w``, with rounded corners); the target belt the points with
    ``success_radius < |p - target| <= success_radius + w``. A point in either
    belt counts once. ``error_handling = 100 * (belt points) / (all points)`` of the
    episode, or of all episodes pooled for the dataset value (the length-weighted
    mean of the episode values).

Every step counts as one point in coverage and error handling, because every step
is one training sample: the scores say how much of what the policy learns from
lies where. Degenerate inputs give documented values, never NaN.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from dpkit.config import DpkitError
from dpkit.data.quality.config import (SCORES, CoverageConfig, DiversityConfig, ErrorHandlingConfig,
                                       QualityConfig, SmoothnessConfig)
from dpkit.data.quality.paths import Paths, Regions, load_paths, resolve_regions


# ---------------------------------------------------------------- smoothness
def smoothness(paths: Paths, cfg: SmoothnessConfig | None = None) -> dict[str, np.ndarray]:
    """Per-episode smoothness and its parts (see the module docstring)."""
    cfg = cfg or SmoothnessConfig()
    E = paths.n_episodes
    ep = paths.episode_ids
    steps = np.diff(paths.points, axis=0)
    same = ep[1:] == ep[:-1]
    steps, step_ep = steps[same], ep[1:][same]
    d = np.linalg.norm(steps, axis=1)
    n = np.bincount(step_ep, minlength=E).astype(np.float64)
    mean = np.bincount(step_ep, d, minlength=E) / np.maximum(n, 1)
    var = np.bincount(step_ep, (d - mean[step_ep]) ** 2, minlength=E) / np.maximum(n, 1)
    moving_ep = mean > cfg.min_step
    cv = np.where(moving_ep, np.sqrt(var) / np.where(moving_ep, mean, 1.0), 0.0)
    evenness = 1.0 / (1.0 + cv)

    moving = d > cfg.min_step
    u = steps[moving] / d[moving][:, None]
    u_ep = step_ep[moving]
    pair = u_ep[1:] == u_ep[:-1]
    cos = np.clip(np.sum(u[1:] * u[:-1], axis=1)[pair], -1.0, 1.0)
    pair_ep = u_ep[1:][pair]
    turn_cost = np.bincount(pair_ep, ((1.0 - cos) / 2.0) ** 2, minlength=E)
    sharp = cos < math.cos(math.radians(cfg.turn_angle_deg))
    turn_backs = np.bincount(pair_ep, sharp.astype(np.float64), minlength=E)
    penalty = np.exp(-cfg.turn_penalty * turn_cost)
    score = np.where(moving_ep, 100.0 * evenness * penalty, 0.0)
    return {"score": score, "cv": cv, "evenness": evenness, "turn_cost": turn_cost,
            "turn_backs": turn_backs.astype(np.int64), "penalty": penalty,
            "pause_share": np.bincount(step_ep, (~moving).astype(np.float64), minlength=E) / np.maximum(n, 1),
            "static": ~moving_ep}


# ---------------------------------------------------------------- coverage
def coverage_grid(regions: Regions, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Grid coordinates over the start rectangle (xs, ys)."""
    def axis(lo, hi):
        n = int(round((hi - lo) / spacing)) + 1
        return np.array([(lo + hi) / 2.0]) if n <= 1 else np.linspace(lo, hi, n)
    return axis(*regions.start_x), axis(*regions.start_y)


def coverage(paths: Paths, regions: Regions, cfg: CoverageConfig | None = None,
             chunk: int = 8192) -> dict[str, np.ndarray]:
    """Per-episode and dataset coverage of the start rectangle."""
    cfg = cfg or CoverageConfig()
    xs, ys = coverage_grid(regions, cfg.grid_spacing)
    gx, gy = np.meshgrid(xs, ys, indexing="xy")                 # (ny, nx)
    grid = np.stack([gx.ravel(), gy.ravel()], axis=1)            # (G, 2)
    E, G = paths.n_episodes, len(grid)
    dens = np.zeros((G, E))
    ep = paths.episode_ids
    inv = 1.0 / (2.0 * cfg.kernel_sigma ** 2)
    for a in range(0, len(paths.points), chunk):
        p, e = paths.points[a:a + chunk], ep[a:a + chunk]
        sq = (grid[:, None, 0] - p[None, :, 0]) ** 2 + (grid[:, None, 1] - p[None, :, 1]) ** 2
        k = np.exp(-sq * inv)
        seg = np.concatenate([[0], np.nonzero(np.diff(e))[0] + 1])
        dens[:, e[seg]] += np.add.reduceat(k, seg, axis=1)
    total = dens.sum(axis=1)
    per_ep = 100.0 * np.mean(1.0 - np.exp(-dens / cfg.saturation), axis=0) if E else np.zeros(0)
    covered = 1.0 - np.exp(-total / cfg.saturation)
    return {"score": per_ep, "dataset": float(100.0 * covered.mean()) if E else 0.0,
            "xs": xs, "ys": ys, "density": total.reshape(gx.shape), "covered": covered.reshape(gx.shape)}


# ---------------------------------------------------------------- diversity
def mean_distance_in_rectangle(a: float, b: float) -> float:
    """Mean distance of two independent uniform points in an a x b rectangle.

    ``d = sqrt(a² + b²)``;
    ``(a³/b² + b³/a² + d (3 - a²/b² - b²/a²)) / 15 + (b²/a ln((a + d)/b) + a²/b ln((b + d)/a)) / 6``.
    A segment (one side 0) gives length / 3; a point gives 0. The unit square gives 0.5214.
    """
    a, b = abs(float(a)), abs(float(b))
    if a == 0.0 or b == 0.0:
        return max(a, b) / 3.0
    d = math.hypot(a, b)
    return ((a ** 3 / b ** 2 + b ** 3 / a ** 2 + d * (3.0 - a ** 2 / b ** 2 - b ** 2 / a ** 2)) / 15.0
            + (b ** 2 / a * math.log((a + d) / b) + a ** 2 / b * math.log((b + d) / a)) / 6.0)


def resample(paths: Paths, n: int, max_block: int = 4_000_000) -> np.ndarray:
    """Each path at ``n`` equal arc-length fractions: (E, n, 2).

    The episodes are padded to one length with their last point (zero-length
    steps), so that every episode's arc length is summed on its own and identical
    paths give bit-identical samples.
    """
    E = paths.n_episodes
    if E == 0:
        return np.zeros((0, n, 2))
    lengths = paths.lengths
    starts = paths.ends - lengths
    tmax = int(lengths.max())
    if tmax == 1:
        return np.repeat(paths.points[starts][:, None], n, axis=1)
    frac = np.linspace(0.0, 1.0, n)
    out = np.empty((E, n, 2))
    rows = max(1, max_block // (n * tmax))
    for a in range(0, E, rows):
        b = min(E, a + rows)
        idx = starts[a:b, None] + np.minimum(np.arange(tmax)[None, :], lengths[a:b, None] - 1)
        P = paths.points[idx]                                          # (r, T, 2)
        seg = np.linalg.norm(np.diff(P, axis=1), axis=2)
        s = np.concatenate([np.zeros((b - a, 1)), np.cumsum(seg, axis=1)], axis=1)   # (r, T)
        q = s[:, -1:] * frac[None, :]                                  # (r, n)
        j = np.clip((s[:, None, :] <= q[:, :, None]).sum(-1) - 1, 0, tmax - 2)
        s0 = np.take_along_axis(s, j, axis=1)
        s1 = np.take_along_axis(s, j + 1, axis=1)
        w = np.where(s1 > s0, (q - s0) / np.where(s1 > s0, s1 - s0, 1.0), 0.0)[..., None]
        p0 = np.take_along_axis(P, j[..., None], axis=1)
        p1 = np.take_along_axis(P, j[..., None] + 1, axis=1)
        out[a:b] = p0 + w * (p1 - p0)
    return out


def pairwise_distances(x: np.ndarray, max_block: int = 4_000_000) -> np.ndarray:
    """(E, E) mean pointwise Euclidean distance between resampled paths (E, n, 2)."""
    E, n = x.shape[:2]
    out = np.zeros((E, E))
    rows = max(1, max_block // max(1, E * n))
    for a in range(0, E, rows):
        diff = x[a:a + rows, None] - x[None]                      # (r, E, n, 2)
        out[a:a + rows] = np.sqrt((diff ** 2).sum(-1)).mean(-1)
    return out


def diversity(paths: Paths, regions: Regions, cfg: DiversityConfig | None = None) -> dict:
    cfg = cfg or DiversityConfig()
    E = paths.n_episodes
    ref = cfg.reference or mean_distance_in_rectangle(regions.start_x[1] - regions.start_x[0],
                                                      regions.start_y[1] - regions.start_y[0])
    if ref <= 0:
        raise DpkitError("the start region is a single point, so diversity has no reference scale; "
                         "set --diversity.reference METRES")
    x = resample(paths, cfg.points)
    D = pairwise_distances(x)
    if E < 2:
        return {"score": np.zeros(E), "dataset": 0.0, "mean_distance": 0.0, "reference": ref,
                "pairs": np.zeros(0), "resampled": x}
    iu = np.triu_indices(E, 1)
    pairs = D[iu]
    per_ep_dist = D.sum(axis=1) / (E - 1)
    mean = float(pairs.mean())
    return {"score": 100.0 * np.minimum(1.0, per_ep_dist / ref), "dataset": 100.0 * min(1.0, mean / ref),
            "mean_distance": mean, "episode_distance": per_ep_dist, "reference": ref,
            "pairs": pairs, "resampled": x}


# ---------------------------------------------------------------- error handling
def belt_masks(points: np.ndarray, regions: Regions) -> tuple[np.ndarray, np.ndarray]:
    """Boolean masks of the points in the start belt and in the target belt."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    (x0, x1), (y0, y1), w = regions.start_x, regions.start_y, regions.belt_width
    dx = np.maximum(np.maximum(x0 - p[:, 0], p[:, 0] - x1), 0.0)
    dy = np.maximum(np.maximum(y0 - p[:, 1], p[:, 1] - y1), 0.0)
    dr = np.hypot(dx, dy)
    start = (dr > 0) & (dr <= w)
    dt = np.hypot(p[:, 0] - regions.target[0], p[:, 1] - regions.target[1])
    target = (dt > regions.success_radius) & (dt <= regions.success_radius + w)
    return start, target


def error_handling(paths: Paths, regions: Regions, cfg: ErrorHandlingConfig | None = None) -> dict:
    E = paths.n_episodes
    start, target = belt_masks(paths.points, regions)
    belt = start | target
    ep = paths.episode_ids
    n = np.maximum(paths.lengths, 1).astype(np.float64)
    per_ep = 100.0 * np.bincount(ep, belt.astype(np.float64), minlength=E) / n
    N = len(paths.points)
    return {"score": per_ep, "dataset": float(100.0 * belt.sum() / N) if N else 0.0,
            "start_belt_share": float(start.mean()) if N else 0.0,
            "target_belt_share": float((target & ~start).mean()) if N else 0.0, "belt": belt}


# ---------------------------------------------------------------- all four
@dataclass
class QualityResult:
    """The four scores of one dataset plus what the figure needs."""

    name: str
    dataset: dict
    episodes: list
    details: dict
    regions: Regions
    plot: dict = field(default_factory=dict, repr=False)
    seconds: float = field(default=0.0, repr=False)    # time score_store took (opening the store included)

    def to_json(self) -> dict:
        return {"store": self.details.get("store"), "dataset": self.dataset, "episodes": self.episodes,
                "details": self.details}


def _r(x: float, nd: int = 4) -> float:
    return float(round(float(x), nd))


def score_paths(paths: dict[str, Paths], regions: Regions, cfg: QualityConfig | None = None,
                name: str = "data") -> QualityResult:
    """Score in-memory paths; ``paths`` maps path names (``ee``, ``cube``...) to :class:`Paths`."""
    cfg = cfg or QualityConfig()
    for part in ("smoothness", "coverage", "diversity", "error_handling"):
        if getattr(cfg, part).path not in paths:
            raise DpkitError(f"no '{getattr(cfg, part).path}' path to score {part} on")
    E = {p.n_episodes for p in paths.values()}
    if len(E) != 1:
        raise DpkitError("all paths must have the same episodes")
    n_ep = E.pop()
    if n_ep == 0:
        raise DpkitError(f"{name}: no episodes to score")
    sm = smoothness(paths[cfg.smoothness.path], cfg.smoothness)
    cov = coverage(paths[cfg.coverage.path], regions, cfg.coverage)
    div = diversity(paths[cfg.diversity.path], regions, cfg.diversity)
    err = error_handling(paths[cfg.error_handling.path], regions, cfg.error_handling)
    dataset = {"smoothness": _r(sm["score"].mean(), 2), "coverage": _r(cov["dataset"], 2),
               "diversity": _r(div["dataset"], 2), "error_handling": _r(err["dataset"], 2)}
    lengths = paths[cfg.smoothness.path].lengths
    episodes = []
    for i in range(n_ep):
        row = {"index": i, "length": int(lengths[i]),
               "smoothness": _r(sm["score"][i], 3), "coverage": _r(cov["score"][i], 3),
               "diversity": _r(div["score"][i], 3), "error_handling": _r(err["score"][i], 3),
               "cv": _r(sm["cv"][i]), "turn_cost": _r(sm["turn_cost"][i]),
               "turn_backs": int(sm["turn_backs"][i]), "pause_share": _r(sm["pause_share"][i])}
        if sm["static"][i]:
            row["static"] = True
        episodes.append(row)
    notes = []
    if n_ep < 2:
        notes.append("one episode: no pairs, diversity is 0 by definition")
    if sm["static"].any():
        notes.append(f"{int(sm['static'].sum())} episode(s) without motion score smoothness 0")
    details = {"episodes": n_ep, "steps": int(lengths.sum()), "regions": regions.as_dict(),
               "paths": {k: getattr(cfg, k).path for k in SCORES},
               "smoothness": {"mean_cv": _r(sm["cv"].mean()), "mean_evenness": _r(sm["evenness"].mean()),
                              "mean_turn_cost": _r(sm["turn_cost"].mean()),
                              "mean_turn_backs": _r(sm["turn_backs"].mean(), 3),
                              "mean_pause_share": _r(sm["pause_share"].mean())},
               "coverage": {"grid": [len(cov["xs"]), len(cov["ys"])],
                            "covered_share": _r(float((cov["covered"] >= 1 - math.exp(-1)).mean()))},
               "diversity": {"mean_distance_m": _r(div["mean_distance"], 5),
                             "reference_m": _r(div["reference"], 5), "pairs": int(len(div["pairs"]))},
               "error_handling": {"start_belt_share": _r(err["start_belt_share"]),
                                  "target_belt_share": _r(err["target_belt_share"])},
               "notes": notes}
    plot = {"paths": paths, "cfg": cfg, "coverage": cov, "pairs": div["pairs"], "belt": err["belt"],
            "reference": div["reference"]}
    return QualityResult(name, dataset, episodes, details, regions, plot)


def score_store(store, cfg: QualityConfig | None = None, name: str | None = None) -> QualityResult:
    """Score an open :class:`~dpkit.data.store.EpisodeStore` (or a path to one)."""
    from dpkit.data.store import EpisodeStore

    t0 = time.perf_counter()
    cfg = cfg or QualityConfig()
    if not isinstance(store, EpisodeStore):
        store = EpisodeStore.open(store)
    if store.n_episodes == 0:
        raise DpkitError(f"store {store.path} has no episodes to score")
    regions = resolve_regions(cfg.regions, store.attrs.get("env_config"))
    paths = load_paths(store, cfg.paths())
    result = score_paths(paths, regions, cfg, name=name or store.path.stem)
    result.details["store"] = str(store.path)
    result.seconds = time.perf_counter() - t0
    return result
