"""Figures of an evaluation: every cube trajectory on the table (seed Fig. 5.2, 5.5) and,
per policy, where and why its episodes failed (:mod:`dpkit.eval.failures`)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Circle, Rectangle  # noqa: E402

from dpkit.envs.config import PushCubeConfig  # noqa: E402
from dpkit.eval.episodes import read_episodes  # noqa: E402
from dpkit.eval.failures import plot_failures  # noqa: E402
from dpkit.figures import save_figure  # noqa: E402


def draw_trajectories(ax, records: list[dict], env: PushCubeConfig, title: str) -> None:
    ok = [r for r in records if r["success"] and r.get("trajectory")]
    bad = [r for r in records if not r["success"] and r.get("trajectory")]
    # Opacity falls with the number of paths so that 1000 episodes show a density, not a
    # solid blot; failures first, successes over them, so neither class hides the other.
    for rows, color in ((bad, "tab:red"), (ok, "tab:green")):
        alpha = min(0.7, max(0.1, 40.0 / max(len(rows), 1)))
        for r in rows:
            xs, ys = zip(*r["trajectory"])
            ax.plot(ys, xs, color=color, lw=0.7, alpha=alpha)
    if bad:
        ends = [r["end"] for r in bad if r.get("end")]
        if ends:
            ex, ey = zip(*ends)
            ax.scatter(ey, ex, marker="x", color="black", s=18 if len(ends) < 200 else 8, lw=0.8, zorder=5,
                       label="failure end")
    (x0, x1), (y0, y1) = env.start_x, env.start_y
    ax.add_patch(Rectangle((y0, x0), y1 - y0, x1 - x0, fill=False, ec="tab:blue", lw=1.5, label="start region"))
    ax.add_patch(Circle((env.target[1], env.target[0]), env.success_radius, fill=False, ec="black", lw=1.5,
                        label="target"))
    n, s = len(records), sum(r["success"] for r in records)
    ax.set_title(f"{title}\n{s}/{n} successful ({100 * s / max(n, 1):.1f} %)", fontsize=9)
    ax.set_xlim(env.workspace_y[1], env.workspace_y[0])   # robot's view: +y to the left
    ax.set_ylim(env.workspace_x[0] - 0.02, env.workspace_x[1] + 0.02)
    ax.set_aspect("equal")
    ax.set_xlabel("y [m]")
    ax.set_ylabel("x [m]")
    ax.plot([], [], color="tab:green", label="success")
    ax.plot([], [], color="tab:red", label="failure")
    ax.legend(fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=3, frameon=False)


def plot_evaluation(out: Path, names: list[str], env: PushCubeConfig) -> list[Path]:
    out = Path(out)
    written = []
    per = {name: read_episodes(out / name / "episodes.jsonl") for name in names}
    for name, records in per.items():
        fig, ax = plt.subplots(figsize=(4.2, 4.8))
        draw_trajectories(ax, records, env, name)
        written.append(save_figure(fig, out / name / "trajectories.png"))
        failures = plot_failures(records, env, f"Failures: {name}", out / name / "failures.png")
        if failures is not None:
            written.append(failures)
    if len(names) > 1:
        cols = min(4, len(names))
        rows = (len(names) + cols - 1) // cols
        fig, axes = plt.subplots(rows, cols, figsize=(4.0 * cols, 4.8 * rows), squeeze=False)
        for ax, name in zip(axes.flat, names):
            draw_trajectories(ax, per[name], env, name)
        for ax in list(axes.flat)[len(names):]:
            ax.axis("off")
        written.append(save_figure(fig, out / "trajectories.png", dpi=100))
    return written
