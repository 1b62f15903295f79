"""The data-quality figure (docs/data-quality.md): four panels per comparison.

(1) trajectories with the start region (red), the belt outlines (blue) and the
points that lie in a belt; (2) a contour of the point density over the start
region's grid, with the line where a grid point counts as 63 % covered;
(3) a histogram of the pairwise trajectory distances; (4) the four scores as bars.
With several stores, panels (1) and (2) get one column per store and (3) and (4)
overlay the stores in one panel each.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from dpkit.data.quality.config import SCORES
from dpkit.data.quality.scores import QualityResult
from dpkit.figures import save_figure

COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:purple", "tab:brown", "tab:pink", "tab:gray", "tab:olive")
LABELS = {"smoothness": "smoothness", "coverage": "coverage", "diversity": "diversity",
          "error_handling": "error handling"}


def _regions_artists(ax, regions) -> None:
    from matplotlib.patches import Circle, FancyBboxPatch, Rectangle

    (x0, x1), (y0, y1), w = regions.start_x, regions.start_y, regions.belt_width
    ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, ec="red", lw=1.6, zorder=4,
                           label="start region"))
    if w > 0:
        ax.add_patch(FancyBboxPatch((x0, y0), x1 - x0, y1 - y0, boxstyle=f"round,pad={w}", fill=False,
                                    ec="blue", lw=1.2, ls="--", zorder=4, label=f"belts ({100 * w:.0f} cm)"))
    tx, ty = regions.target
    ax.add_patch(Circle((tx, ty), regions.success_radius, fill=False, ec="green", lw=1.6, zorder=4,
                        label="target"))
    if w > 0:
        ax.add_patch(Circle((tx, ty), regions.success_radius + w, fill=False, ec="blue", lw=1.2, ls="--",
                            zorder=4))


def _trajectories(ax, res: QualityResult, color: str) -> None:
    from matplotlib.collections import LineCollection

    cfg = res.plot["cfg"]
    paths = res.plot["paths"][cfg.error_handling.path]
    segs = [p for p in paths.split() if len(p) > 1]
    alpha = float(np.clip(8.0 / max(1, len(segs)) ** 0.5, 0.15, 0.8))
    ax.add_collection(LineCollection(segs, colors=color, linewidths=0.7, alpha=alpha, zorder=2))
    belt = res.plot["belt"]
    if belt.any():
        pts = paths.points[belt]
        ax.scatter(pts[:, 0], pts[:, 1], s=1.5, c="black", alpha=0.35, lw=0, zorder=3, label="points in belts")
    first = np.array([p[0] for p in paths.split()])
    ax.scatter(first[:, 0], first[:, 1], s=5, c=color, edgecolors="none", zorder=3)
    _regions_artists(ax, res.regions)
    pts = paths.points
    r = res.regions
    lo = np.minimum(pts.min(axis=0), [r.start_x[0] - r.belt_width, r.start_y[0] - r.belt_width]) - 0.02
    hi = np.maximum(pts.max(axis=0), [r.target[0] + r.success_radius + r.belt_width,
                                      r.start_y[1] + r.belt_width]) + 0.02
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{res.name}: {cfg.error_handling.path} paths, error handling "
                 f"{res.dataset['error_handling']:.1f}", fontsize=9)
    ax.legend(loc="upper right", fontsize=6, framealpha=0.8)


def _coverage(fig, ax, res: QualityResult) -> None:
    cov = res.plot["coverage"]
    cfg = res.plot["cfg"]
    xs, ys, dens = cov["xs"], cov["ys"], cov["density"]
    level = np.log10(1.0 + dens)
    if len(xs) > 1 and len(ys) > 1:
        cs = ax.contourf(xs, ys, level, levels=12, cmap="viridis")
        sat = np.log10(1.0 + cfg.coverage.saturation)
        if level.min() < sat < level.max():
            line = ax.contour(xs, ys, level, levels=[sat], colors="white", linewidths=1.2)
            ax.clabel(line, fmt={sat: "63 %"}, fontsize=7)
        fig.colorbar(cs, ax=ax, label="log10(1 + density)", fraction=0.08, pad=0.02)
    else:
        ax.scatter(np.repeat(xs, len(ys)), np.tile(ys, len(xs)), c=level.T.ravel(), cmap="viridis")
    gx, gy = np.meshgrid(xs, ys)
    ax.scatter(gx.ravel(), gy.ravel(), s=1, c="white", alpha=0.5)
    share = float((cov["covered"] >= 1 - np.exp(-1)).mean())
    ax.text(0.02, 0.02, f"min density {dens.min():.1f}, saturation {cfg.coverage.saturation:g}\n"
            f"grid points >= 63 % covered: {100 * share:.0f} %", transform=ax.transAxes, fontsize=7,
            va="bottom", ha="left", bbox=dict(boxstyle="round", fc="white", alpha=0.8))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"{res.name}: coverage {res.dataset['coverage']:.1f} ({cfg.coverage.path}, "
                 f"grid {len(xs)}x{len(ys)}, σ {100 * cfg.coverage.kernel_sigma:.0f} cm)", fontsize=9)


def _diversity(ax, results: list[QualityResult]) -> None:
    pairs = [r.plot["pairs"] * 100 for r in results]
    top = max([p.max() for p in pairs if len(p)] + [1.0])
    bins = np.linspace(0.0, top, 40)
    for i, (res, p) in enumerate(zip(results, pairs)):
        color = COLORS[i % len(COLORS)]
        if len(p):
            ax.hist(p, bins=bins, histtype="step" if len(results) > 1 else "bar", color=color, lw=1.4,
                    alpha=1.0 if len(results) > 1 else 0.8, label=f"{res.name} (diversity {res.dataset['diversity']:.1f})")
            ax.axvline(p.mean(), color=color, ls="--", lw=1)
        else:
            ax.plot([], [], color=color, label=f"{res.name}: one episode, no pairs")
    ref = results[0].plot["reference"] * 100
    ax.axvline(ref, color="black", ls=":", lw=1.2, label=f"reference {ref:.1f} cm")
    ax.set_xlabel("pairwise distance of trajectories [cm]")
    ax.set_ylabel("pairs")
    ax.set_title("diversity: pairwise distances (dashed: mean)", fontsize=9)
    ax.legend(fontsize=7)


def _bars(ax, results: list[QualityResult]) -> None:
    n = len(results)
    x = np.arange(len(SCORES))
    width = 0.8 / n
    for i, res in enumerate(results):
        vals = [res.dataset[k] for k in SCORES]
        pos = x - 0.4 + width * (i + 0.5)
        bars = ax.bar(pos, vals, width, color=COLORS[i % len(COLORS)], label=res.name)
        for b, v in zip(bars, vals):
            ax.text(b.get_x() + b.get_width() / 2, v + 1, f"{v:.1f}", ha="center", va="bottom",
                    fontsize=7 if n < 4 else 5)
    ax.set_xticks(x, [LABELS[k] for k in SCORES])
    ax.set_ylim(0, 110)
    ax.set_ylabel("score (0-100)")
    ax.set_title("data-quality scores", fontsize=9)
    if n > 1:
        ax.legend(fontsize=7)


def plot_quality(results: list[QualityResult], path: str | Path) -> Path:
    """Write the four-panel figure for one or several scored stores."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    n = len(results)
    if n == 1:
        fig, axes = plt.subplots(2, 2, figsize=(12, 10))
        _trajectories(axes[0, 0], results[0], COLORS[0])
        _coverage(fig, axes[0, 1], results[0])
        _diversity(axes[1, 0], results)
        _bars(axes[1, 1], results)
    else:
        fig = plt.figure(figsize=(5.2 * n, 15))
        grid = fig.add_gridspec(3, 2 * n, height_ratios=[1.25, 0.9, 0.8])
        for i, res in enumerate(results):
            _trajectories(fig.add_subplot(grid[0, 2 * i:2 * i + 2]), res, COLORS[i % len(COLORS)])
            _coverage(fig, fig.add_subplot(grid[1, 2 * i:2 * i + 2]), res)
        _diversity(fig.add_subplot(grid[2, :n]), results)
        _bars(fig.add_subplot(grid[2, n:]), results)
    fig.suptitle("data quality: " + " vs ".join(r.name for r in results), fontsize=12)
    return save_figure(fig, path)
