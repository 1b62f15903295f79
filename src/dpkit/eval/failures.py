"""Where and why the cube is lost: each failed push-cube episode gets one failure mode,
read off its logged cube (and end-effector) path, and a figure shows where the failed
episodes started and how often each mode happened (docs/evaluation.md, "Failures").

The modes, tested in this order (distances in the table plane; ``near`` = 5 cm):

``untouched``
    the cube moved less than 1 cm in the whole episode: the arm never pushed it.
``near miss``
    the episode ended with the cube within ``near`` of the target (but outside the
    success radius): time ran out on the last centimetres.
``overshot``
    the cube came within ``near`` of the target and was then pushed away again.
``left the cube``
    the cube stopped (moved < 5 mm over the last 40 steps) far from the target, with
    the end effector more than a cube's width away from it: the arm went elsewhere.
``stuck at the cube``
    the cube stopped far from the target with the end effector beside it: pushing
    without moving it (a corner, a wrong side), or waiting.
``still pushing``
    the cube was still moving when time ran out, far from the target.
``crashed``
    the episode's worker died.

Episodes without a logged path (``--trajectories false``, generic envs) get no mode.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from dpkit.figures import save_figure

MODES = ("untouched", "near miss", "overshot", "left the cube", "stuck at the cube", "still pushing", "crashed")
COLORS = {"untouched": "tab:gray", "near miss": "tab:olive", "overshot": "tab:purple",
          "left the cube": "tab:red", "stuck at the cube": "tab:orange", "still pushing": "tab:blue",
          "crashed": "black"}
NEAR_M = 0.05          # "near the target"
MOVED_M = 0.01         # less than this in a whole episode: the cube was not pushed
TAIL_STEPS = 40        # the end of an episode: the last 40 control steps (2 s at 20 Hz)
STILL_M = 0.005        # less than this over the tail: the cube had stopped


def classify(record: dict, target, cube_size: float = 0.05) -> str | None:
    """The failure mode of one episode record (None for a success or an unlogged path)."""
    if record.get("crashed"):
        return "crashed"
    if record.get("success"):
        return None
    traj = np.asarray(record.get("trajectory") or [], dtype=float)
    if traj.ndim != 2 or len(traj) < 2:
        return None
    dist = np.linalg.norm(traj[:, :2] - np.asarray(target, dtype=float)[:2], axis=1)
    if np.linalg.norm(np.diff(traj[:, :2], axis=0), axis=1).sum() < MOVED_M:
        return "untouched"
    if dist[-1] < NEAR_M:
        return "near miss"
    if dist.min() < NEAR_M:
        return "overshot"
    tail = traj[-TAIL_STEPS:, :2]
    if np.linalg.norm(np.diff(tail, axis=0), axis=1).sum() >= STILL_M:
        return "still pushing"
    ee = record.get("ee_trajectory")
    if not ee:                      # an older record: the arm's path was not logged
        return "stuck at the cube"
    gap = float(np.linalg.norm(np.asarray(ee[-1], dtype=float)[:2] - traj[-1, :2]))
    return "left the cube" if gap > cube_size * (0.5 + math.sqrt(0.5)) + 0.01 else "stuck at the cube"


def failure_modes(records: list[dict], target, cube_size: float = 0.05) -> dict | None:
    """Counts of every mode over ``records`` (None when no failure could be classified
    and there were failures, i.e. the paths were not logged)."""
    counts = {m: 0 for m in MODES}
    failed = unlogged = 0
    for r in records:
        if r.get("success"):
            continue
        failed += 1
        mode = classify(r, target, cube_size)
        if mode is None:
            unlogged += 1
        else:
            counts[mode] += 1
    if failed and unlogged == failed:
        return None
    return {"counts": counts, "failures": failed, "unclassified": unlogged, "episodes": len(records)}


def start_distance(record: dict, target) -> float:
    """How far (m, in the table plane) the episode's cube started from the target."""
    return float(np.linalg.norm(np.asarray(record["start"][:2], dtype=float) - np.asarray(target, dtype=float)[:2]))


def _binned_success(records: list[dict], target, bins: int = 5):
    from dpkit.stats import wilson_interval
    rows = [(start_distance(r, target), bool(r["success"])) for r in records if r.get("start")]
    if len(rows) < bins:
        return []
    rows.sort()
    out = []
    for part in np.array_split(np.arange(len(rows)), bins):
        d = [rows[i][0] for i in part]
        s = sum(rows[i][1] for i in part)
        lo, hi = wilson_interval(s, len(part))
        out.append((float(np.mean(d)), s / len(part), lo, hi, min(d), max(d)))
    return out


def plot_failures(records: list[dict], env, title: str, path: Path) -> Path | None:
    """One figure of ``records``: start positions coloured by outcome, the modes' counts,
    success against the start's distance from the target. None when nothing to show."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Rectangle

    modes = failure_modes(records, env.target, env.cube_size)
    if modes is None or not records:
        return None
    fig, axes = plt.subplots(1, 3, figsize=(13.5, 4.6), gridspec_kw={"width_ratios": [1.4, 1.0, 1.0]})
    ax = axes[0]
    ok = [r["start"] for r in records if r.get("success") and r.get("start")]
    if ok:
        x, y = zip(*[(s[0], s[1]) for s in ok])
        ax.scatter(y, x, s=8, color="tab:green", alpha=0.5, lw=0, label="success")
    mode_of = [classify(r, env.target, env.cube_size) for r in records]
    for mode in MODES:
        pts = [r["start"] for r, m in zip(records, mode_of) if r.get("start") and m == mode]
        if pts:
            x, y = zip(*[(s[0], s[1]) for s in pts])
            ax.scatter(y, x, s=16, color=COLORS[mode], marker="x", lw=1.0, label=mode)
    (x0, x1), (y0, y1) = env.start_x, env.start_y
    ax.add_patch(Rectangle((y0, x0), y1 - y0, x1 - x0, fill=False, ec="tab:blue", lw=1.0))
    ax.add_patch(Circle((env.target[1], env.target[0]), env.success_radius, fill=False, ec="black", lw=1.2))
    ax.set_xlim(max(y1, env.target[1]) + 0.03, min(y0, env.target[1]) - 0.03)   # robot's view: +y left
    ax.set_ylim(x0 - 0.03, max(x1, env.target[0]) + 0.03)
    ax.set_aspect("equal")
    ax.set_xlabel("y [m]")
    ax.set_ylabel("x [m]")
    ax.set_title("start of each episode (target: circle)", fontsize=9)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.25), ncol=4, frameon=False)

    ax = axes[1]
    n = max(modes["episodes"], 1)
    shown = [m for m in MODES if modes["counts"][m] or m != "crashed"]
    vals = [100.0 * modes["counts"][m] / n for m in shown]
    ax.barh(range(len(shown)), vals, color=[COLORS[m] for m in shown])
    for i, m in enumerate(shown):
        ax.text(vals[i] + 0.3, i, f"{modes['counts'][m]}", va="center", fontsize=8)
    ax.set_yticks(range(len(shown)))
    ax.set_yticklabels(shown, fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("share of all episodes [%]")
    ax.set_xlim(0, max(vals + [1.0]) * 1.25)
    ax.set_title(f"{modes['failures']} failures of {modes['episodes']} episodes", fontsize=9)
    ax.grid(axis="x", alpha=0.3)

    ax = axes[2]
    bins = _binned_success(records, env.target)
    if bins:
        d = [100 * b[0] for b in bins]
        rate = [100 * b[1] for b in bins]
        err = [[100 * (b[1] - b[2]) for b in bins], [100 * (b[3] - b[1]) for b in bins]]
        ax.errorbar(d, rate, yerr=err, fmt="o-", color="tab:green", capsize=3, ms=4)
    ax.set_xlabel("start distance from the target [cm]")
    ax.set_ylabel("success [%] (Wilson 95 % CI)")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.set_title("success by start distance (5 equal-count bins)", fontsize=9)
    fig.suptitle(title, fontsize=10)
    return save_figure(fig, path)
