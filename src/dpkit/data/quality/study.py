"""Do the data-quality scores predict success? (issue 31, item 4)

Reads the results files of ``experiments/quality-study.yaml`` (one per training seed: each
holds the stores' dataset scores and one policy per store evaluated on the same seeded
episodes) and measures, for each score, Spearman's rank correlation between the score of
a store and the success of the policy trained on it:

- per store, the success rate of each training seed and their mean (the correlations use
  the mean), and the pooled Wilson interval;
- rho with a 95 % bootstrap interval (the stores resampled with replacement, and each
  resampled store's success redrawn from its episodes, so evaluation noise is in it too)
  and a permutation p-value (two-sided: how often shuffled successes give |rho| at least
  as large);
- the number of demonstrations as a baseline predictor beside the four scores.

:func:`study` does the numbers (deterministic: fixed generator seeds); ``benchmarks/
quality_vs_success.py`` writes them with the scatter figure, ``scripts/render_results.py``
renders docs/data-quality.md's tables from the same results files.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy.stats import rankdata

from dpkit.config import DpkitError
from dpkit.data.quality.config import SCORES
from dpkit.figures import save_figure
from dpkit.stats import wilson_interval

PREDICTORS = tuple(SCORES) + ("episodes",)


def rho_rows(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Spearman's rho of each row pair of ``x`` and ``y`` (ties: average ranks); NaN where a
    row is constant (it has no rank order)."""
    rx, ry = rankdata(np.atleast_2d(x), axis=1), rankdata(np.atleast_2d(y), axis=1)
    rx, ry = rx - rx.mean(axis=1, keepdims=True), ry - ry.mean(axis=1, keepdims=True)
    den = np.sqrt((rx ** 2).sum(axis=1) * (ry ** 2).sum(axis=1))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, (rx * ry).sum(axis=1) / np.where(den > 0, den, 1.0), np.nan)


def load(paths: list[str | Path], score_step: str = "scores", eval_step: str = "k10", first_episode: int = 0) -> dict:
    """``{"stores": {name: {scores..., "episodes", "seeds": [{seed, successes, n, episode_success}]}}}``
    from the results files of one or more training seeds (the same stores in each).
    ``first_episode``: only the evaluation episodes from that index on (those no recording
    attempt started from, when the evaluation shared the recording's seed: benchmarks/heldout.py)."""
    stores: dict[str, dict] = {}
    seeds = []
    for path in paths:
        doc = json.loads(Path(path).read_text())
        try:
            scores, ev = doc["scores"][score_step], doc["evaluations"][eval_step]
        except KeyError as exc:
            raise DpkitError(f"{path}: no {exc} in its results (a quality-study results file is needed)") from None
        seed = (doc.get("vars") or {}).get("seed")
        seeds.append(seed)
        for pol in ev["policies"]:
            name = pol["name"]
            if name not in scores:
                raise DpkitError(f"{path}: policy '{name}' has no store of that name in step '{score_step}'")
            entry = stores.setdefault(name, {**scores[name], "seeds": []})
            if {k: entry[k] for k in scores[name]} != scores[name]:
                raise DpkitError(f"{path}: store '{name}' scores differently from the other files")
            outcome = pol["episode_success"][first_episode:]
            if first_episode and not outcome:
                raise DpkitError(f"{path}: policy '{name}' has no episode from index {first_episode} on")
            entry["seeds"].append({"seed": seed, "successes": outcome.count("1") if first_episode else pol["successes"],
                                   "episodes": len(outcome) if first_episode else pol["episodes"],
                                   "episode_success": outcome})
    if len(set(seeds)) != len(seeds):
        raise DpkitError(f"two results files of one training seed: {seeds}")
    for name, entry in stores.items():
        if len(entry["seeds"]) != len(paths):
            raise DpkitError(f"store '{name}' is not in every results file")
    return {"stores": stores, "training_seeds": seeds, "first_episode": first_episode}


def study(data: dict, draws: int = 10_000, seed: int = 0) -> dict:
    """The per-store table and, for each predictor, rho, its bootstrap interval and p."""
    names = sorted(data["stores"])
    st = [data["stores"][n] for n in names]
    rates = np.array([[s["successes"] / s["episodes"] for s in e["seeds"]] for e in st])      # store x seed
    mean = rates.mean(axis=1)
    outcomes = [np.array([[c == "1" for c in s["episode_success"]] for s in e["seeds"]]) for e in st]
    table = []
    for name, e, r in zip(names, st, rates):
        succ, n = sum(s["successes"] for s in e["seeds"]), sum(s["episodes"] for s in e["seeds"])
        table.append({"store": name, "demos": e["episodes"], **{k: e[k] for k in SCORES},
                      "success_by_seed": r.tolist(), "success_mean": float(r.mean()),
                      "success_sd": float(r.std(ddof=1)) if len(r) > 1 else None,
                      "pooled": {"successes": succ, "episodes": n, "ci95": list(wilson_interval(succ, n))}})
    rng = np.random.default_rng(seed)
    k = len(names)
    boot_idx = rng.integers(0, k, size=(draws, k))
    # each resampled store's success redrawn: its seeds' episodes, with replacement
    boot_y = np.empty((draws, k))
    for j, idx in enumerate(boot_idx.T):
        for i in np.unique(idx):
            rows = np.flatnonzero(idx == i)
            o = outcomes[i]                                           # seed x episode
            picks = rng.integers(0, o.shape[1], size=(len(rows), o.shape[1]))
            boot_y[rows, j] = o[:, picks].mean(axis=(0, 2))
    perm = np.array([rng.permutation(k) for _ in range(draws)])
    corr = {}
    for key in PREDICTORS:
        x = np.array([float(e[key]) for e in st])
        rho = float(rho_rows(x, mean)[0])
        b = rho_rows(x[boot_idx], boot_y)
        b = b[np.isfinite(b)]
        p_null = rho_rows(np.broadcast_to(x, perm.shape), mean[perm])
        p = float((np.sum(np.abs(p_null) >= abs(rho) - 1e-12) + 1) / (draws + 1)) if np.isfinite(rho) else None
        ci = [float(np.quantile(b, 0.025)), float(np.quantile(b, 0.975))] if b.size else None
        corr[key] = {"rho": rho if np.isfinite(rho) else None, "ci95": ci, "p_permutation": p, "stores": k}
    return {"training_seeds": data["training_seeds"], "stores": table, "correlations": corr,
            "method": {"draws": draws, "seed": seed,
                       **({"first_episode": data["first_episode"]} if data.get("first_episode") else {}),
                       "rho": "Spearman, scores vs mean success over training seeds",
                       "ci95": "bootstrap: stores resampled, each one's success redrawn from its episodes",
                       "p": "two-sided permutation of the mean successes"}}


def scatter(result: dict, path: str | Path) -> Path:
    """One panel per predictor: each store's score against its success (a grey dot per
    training seed, the mean with its pooled Wilson interval), labelled, rho in the title."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = list(result["correlations"])
    cols = 3
    rows = -(-len(keys) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.6 * rows), sharey=True, squeeze=False)
    for ax in axes.flat[len(keys):]:
        ax.set_visible(False)
    for ax, key in zip(axes.flat, keys):
        for row in result["stores"]:
            x = row["demos"] if key == "episodes" else row[key]
            lo, hi = row["pooled"]["ci95"]
            m = 100 * row["success_mean"]
            ax.errorbar([x], [m], yerr=[[m - 100 * lo], [100 * hi - m]], fmt="o", ms=4, color="C0",
                        ecolor="C0", elinewidth=0.8, capsize=2, zorder=3)
            ax.scatter([x] * len(row["success_by_seed"]), [100 * r for r in row["success_by_seed"]],
                       s=9, color="0.55", zorder=2)
            ax.annotate(row["store"], (x, m), fontsize=7, xytext=(4, 2), textcoords="offset points")
        c = result["correlations"][key]
        rho = ("ρ undefined (one value)" if c["rho"] is None else
               f"ρ = {c['rho']:+.2f} [{c['ci95'][0]:+.2f}, {c['ci95'][1]:+.2f}], p = {c['p_permutation']:.2g}")
        ax.set_title(f"{key.replace('_', ' ')}: {rho}", fontsize=9)
        ax.set_xlabel("demonstrations" if key == "episodes" else f"{key.replace('_', ' ')} score")
        ax.grid(alpha=0.3)
    for ax in axes[:, 0]:
        ax.set_ylabel("success at K = 10 (%)")
    n = len(result["training_seeds"])
    fig.suptitle(f"data-quality scores vs success: {len(result['stores'])} stores, one policy per store and "
                 f"training seed ({n} seed{'s' if n != 1 else ''}; grey: each seed, blue: mean with the pooled "
                 "95 % interval)", fontsize=10)
    return save_figure(fig, path, dpi=130)
