"""The figures of ``dpkit report``: success rates with their intervals, seed groups, and
the trajectory and failure figures that the evaluations wrote."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from dpkit.figures import save_figure  # noqa: E402


def success_figure(policies: list[dict], path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(max(4.0, 1.1 * len(policies) + 1.5), 3.4))
    xs = range(len(policies))
    rates = [100 * p["success_rate"] for p in policies]
    err = [[max(0.0, 100 * (p["success_rate"] - p["ci95"][0])) for p in policies],   # matplotlib refuses < 0
           [max(0.0, 100 * (p["ci95"][1] - p["success_rate"])) for p in policies]]
    ax.bar(xs, rates, yerr=err, capsize=4, color="tab:blue", alpha=0.8)
    ax.set_xticks(list(xs))
    ax.set_xticklabels([p["name"] for p in policies], rotation=25, ha="right", fontsize=8)
    ax.set_ylabel("success rate [%] (95 % CI)")
    ax.set_ylim(0, 100)
    ax.grid(axis="y", alpha=0.3)
    return save_figure(fig, path)


def seed_figure(groups: list[dict], policies: list[dict], path: Path) -> Path:
    """Per seed group: every seed's success rate as a dot, the mean with its t interval
    over seeds (thick), and the pooled Wilson interval of all episodes (thin, offset)."""
    rate = {p["name"]: 100 * p["success_rate"] for p in policies}
    fig, ax = plt.subplots(figsize=(max(4.0, 1.2 * len(groups) + 1.5), 3.4))
    for i, g in enumerate(groups):
        mean = 100 * g["success_mean"]
        lo, hi = (100 * v for v in g["seed_ci95"])
        ax.errorbar(i, mean, yerr=[[mean - lo], [hi - mean]], fmt="o", color="tab:blue", ms=7,
                    capsize=5, lw=2, label="mean, t 95 % CI over seeds" if i == 0 else None)
        pooled = 100 * g["successes"] / max(g["episodes"], 1)
        plo, phi = (100 * v for v in g["pooled_ci95"])
        ax.errorbar(i + 0.2, pooled, yerr=[[pooled - plo], [phi - pooled]], fmt="s", color="tab:gray",
                    ms=4, capsize=3, lw=1, label="pooled episodes, Wilson 95 % CI" if i == 0 else None)
        ax.scatter([i - 0.15] * len(g["members"]), [rate[m] for m in g["members"]], color="tab:orange",
                   s=18, zorder=3, label="one training seed" if i == 0 else None)
    ax.set_xticks(range(len(groups)))
    ax.set_xticklabels([g["name"] for g in groups], rotation=25, ha="right", fontsize=8)
    ax.set_xlim(-0.6, len(groups) - 0.4)
    ax.set_ylabel("success rate [%]")
    ax.set_ylim(0, 100)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    return save_figure(fig, path)


def report_figures(policies: list[dict], out: Path, groups: list[dict] = ()) -> list[tuple[str, Path]]:
    """(caption, PNG) of the report: success rates, the seed groups, and each evaluation's
    trajectory and failure figures where they exist."""
    figs = [("Success rates with 95 % Wilson intervals", success_figure(policies, out / "success.png"))]
    if groups:
        figs.append(("Across training seeds: each seed, the mean with its t interval, the pooled interval",
                     seed_figure(groups, policies, out / "seeds.png")))
    seen = set()
    for p in policies:
        d = Path(p["_dir"])
        combined = d / "trajectories.png"
        single = d / p["name"].split(" (")[0] / "trajectories.png"
        for f, caption in ((combined, f"Cube trajectories ({d.name})"),
                           (single, f"Cube trajectories: {p['name']}")):
            if f.is_file() and f not in seen:
                seen.add(f)
                figs.append((caption, f))
                break
    for p in policies:          # where and why each policy failed (dpkit.eval.failures)
        f = Path(p["_dir"]) / p["name"].split(" (")[0] / "failures.png"
        if f.is_file() and f not in seen:
            seen.add(f)
            figs.append((f"Failures of {p['name']}: where the episodes started, why they failed", f))
    return figs
