"""Issue 3 acceptance: data-quality scores of 199-episode `smooth` and `grid` stores.

    python benchmarks/score_datasets.py [--dir /tmp/dq] [--episodes 199] [--seed 0]

Reuses ``DIR/smooth.zarr`` and ``DIR/grid.zarr`` when they hold at least the
requested number of episodes, otherwise records them with
``dpkit record --expert E --episodes N --seed S --out DIR/E.zarr --workers 2``.
Then scores both with the default (documented) parameters, times the scoring,
and adds checks that do not change the scores: bootstrap 95 % intervals of the
smooth-minus-grid differences, coverage of the first few episodes (the score is
not pinned at 100), and the ordering under other belt widths / smoothness paths.
Writes ``benchmarks/results/data_quality.json`` and ``data_quality.md``.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from dpkit.data.quality import SCORES, Paths, QualityConfig, load_paths, resolve_regions, score_paths, score_store
from dpkit.data.store import EpisodeStore

SEED_THESIS = {"smoothness": {"good": 63.2, "bad": 53.8}, "error_handling": {"good": 78.4, "bad": 72.8}}
RESULTS = Path(__file__).resolve().parent / "results"


def ensure_store(path: Path, expert: str, episodes: int, seed: int) -> dict:
    if path.exists():
        store = EpisodeStore.open(path)
        if store.n_episodes >= episodes:
            return {"recorded": False, "episodes": store.n_episodes,
                    "recordings": store.attrs.get("recordings", [])}
        raise SystemExit(f"{path} holds {store.n_episodes} < {episodes} episodes; remove it or pick another --dir")
    cmd = [sys.executable, "-m", "dpkit", "record", "--expert", expert, "--episodes", str(episodes),
           "--seed", str(seed), "--out", str(path), "--workers", "2"]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True)
    return {"recorded": True, "episodes": episodes, "record_seconds": round(time.perf_counter() - t0, 1),
            "command": " ".join(cmd[2:])}


def subset(paths: dict[str, Paths], idx: np.ndarray) -> dict[str, Paths]:
    out = {}
    for name, p in paths.items():
        eps = p.split()
        out[name] = Paths.from_list([eps[i] for i in idx])
    return out


def bootstrap_diff(a: np.ndarray, b: np.ndarray, weights_a=None, weights_b=None, n: int = 2000,
                   seed: int = 0) -> list[float]:
    """95 % percentile interval of mean(a) - mean(b), resampling episodes (weighted means if given)."""
    rng = np.random.default_rng(seed)
    wa = np.ones(len(a)) if weights_a is None else weights_a
    wb = np.ones(len(b)) if weights_b is None else weights_b
    ia = rng.integers(0, len(a), size=(n, len(a)))
    ib = rng.integers(0, len(b), size=(n, len(b)))
    ma = (a[ia] * wa[ia]).sum(1) / wa[ia].sum(1)
    mb = (b[ib] * wb[ib]).sum(1) / wb[ib].sum(1)
    lo, hi = np.percentile(ma - mb, [2.5, 97.5])
    return [round(float(lo), 2), round(float(hi), 2)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dir", default="/tmp/dq")
    ap.add_argument("--episodes", type=int, default=199)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    root = Path(args.dir)
    root.mkdir(parents=True, exist_ok=True)
    cfg = QualityConfig()
    stores, results, timings, sources = {}, {}, {}, {}
    for expert in ("smooth", "grid"):
        path = root / f"{expert}.zarr"
        sources[expert] = ensure_store(path, expert, args.episodes, args.seed)
        stores[expert] = path
        runs = []
        for _ in range(3):
            t0 = time.perf_counter()
            res = score_store(path, cfg, name=expert)
            runs.append(time.perf_counter() - t0)
        results[expert] = res
        timings[expert] = {"first_s": round(runs[0], 3), "best_s": round(min(runs), 3),
                           "episodes": res.details["episodes"], "steps": res.details["steps"]}
    # The whole command, a fresh process: imports, both stores, JSON and the comparison figure.
    out_dir = root / "scores"
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "dpkit", "score", str(stores["smooth"]), str(stores["grid"]),
                    "--out", str(out_dir)], check=True)
    cli_seconds = time.perf_counter() - t0
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "dpkit", "score", str(stores["smooth"]), "--out", str(root / "scores-smooth"),
                    "--no-figure"], check=True, stdout=subprocess.DEVNULL)
    cli_one_seconds = time.perf_counter() - t0

    s, g = results["smooth"], results["grid"]
    per = {k: {e: np.array([ep[k] for ep in results[e].episodes]) for e in results} for k in SCORES}
    lengths = {e: np.array([ep["length"] for ep in results[e].episodes], dtype=float) for e in results}
    ci = {"smoothness": bootstrap_diff(per["smoothness"]["smooth"], per["smoothness"]["grid"]),
          # the dataset value is the pooled share = the length-weighted mean of the episode values
          "error_handling": bootstrap_diff(per["error_handling"]["smooth"], per["error_handling"]["grid"],
                                           lengths["smooth"], lengths["grid"])}

    # Coverage of the first k episodes: shows where the 199-episode value saturates.
    cov_subsets = {}
    for e, path in stores.items():
        store = EpisodeStore.open(path)
        paths = load_paths(store, cfg.paths())
        regions = resolve_regions(cfg.regions, store.attrs.get("env_config"))
        row = {}
        for k in (5, 10, 25, 50, 100, store.n_episodes):
            r = score_paths(subset(paths, np.arange(k)), regions, cfg, name=e)
            row[str(k)] = r.dataset["coverage"]
        cov_subsets[e] = row

    # Does error handling see the recoveries the smooth expert demonstrates on purpose?
    validity = {}
    store = EpisodeStore.open(stores["smooth"])
    eh = per["error_handling"]["smooth"]
    for flag in ("nudge", "overshoot"):
        if flag in store.meta_keys:
            m = store.meta(flag).astype(bool)
            validity[flag] = {"episodes_with": int(m.sum()),
                              "error_handling_with": round(float(eh[m].mean()), 2) if m.any() else None,
                              "error_handling_without": round(float(eh[~m].mean()), 2) if (~m).any() else None}

    # Robustness of the ordering (not used to choose anything; the defaults are fixed).
    variants = {"belt_width 0.03": ("regions", "belt_width", 0.03),
                "belt_width 0.07": ("regions", "belt_width", 0.07),
                "smoothness on ee_target": ("smoothness", "path", "ee_target"),
                "error handling on ee": ("error_handling", "path", "ee")}
    robustness = {}
    for label, (part, key, value) in variants.items():
        c = copy.deepcopy(cfg)
        setattr(getattr(c, part), key, value)
        robustness[label] = {e: score_store(stores[e], c, name=e).dataset for e in stores}

    doc = {"stores": {e: {"path": str(stores[e]), **sources[e], "dataset": results[e].dataset,
                          "details": {k: results[e].details[k] for k in
                                      ("smoothness", "diversity", "error_handling", "coverage", "regions")}}
                      for e in stores},
           "seed_thesis_table_5_2": SEED_THESIS,
           "smooth_minus_grid": {k: round(s.dataset[k] - g.dataset[k], 2) for k in SCORES},
           "smooth_minus_grid_ci95": ci,
           "timing": {"score_store": timings, "cli_two_stores_with_figure_s": round(cli_seconds, 2),
                      "cli_one_store_no_figure_s": round(cli_one_seconds, 2)},
           "coverage_first_k_episodes": cov_subsets, "robustness": robustness,
           "smooth_error_handling_by_demonstrated_recovery": validity,
           "machine": {"python": platform.python_version(), "cpus": os.cpu_count(), "platform": platform.platform()},
           "config": "defaults of dpkit.data.quality.QualityConfig"}
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "data_quality.json").write_text(json.dumps(doc, indent=1))

    lines = ["| score | smooth (dpkit) | grid (dpkit) | smooth - grid [95 % CI] | seed good (3) | seed bad (1) |",
             "|---|---|---|---|---|---|"]
    for k in SCORES:
        seed = SEED_THESIS.get(k, {})
        c = ci.get(k)
        diff = f"{s.dataset[k] - g.dataset[k]:+.1f}" + (f" [{c[0]:+.1f}, {c[1]:+.1f}]" if c else "")
        lines.append(f"| {k.replace('_', ' ')} | {s.dataset[k]:.1f} | {g.dataset[k]:.1f} | {diff} | "
                     f"{seed.get('good', '-')} | {seed.get('bad', '-')} |")
    lines.append("")
    lines.append(f"Scoring 199 episodes (open + load + all four scores): smooth {timings['smooth']['best_s']:.2f} s "
                 f"(first run {timings['smooth']['first_s']:.2f} s), grid {timings['grid']['best_s']:.2f} s; "
                 f"`dpkit score` of both stores with the figure, fresh process: {cli_seconds:.1f} s; "
                 f"one store without figure: {cli_one_seconds:.1f} s ({os.cpu_count()} CPU cores).")
    lines.append("")
    lines.append("Coverage of the first k episodes: " + "; ".join(
        f"{e}: " + ", ".join(f"{k} -> {v:.1f}" for k, v in row.items()) for e, row in cov_subsets.items()))
    lines.append("")
    lines.append("Smooth store, mean per-episode error handling with / without a demonstrated recovery: " + "; ".join(
        f"{f} ({v['episodes_with']} episodes): {v['error_handling_with']} / {v['error_handling_without']}"
        for f, v in validity.items()))
    lines.append("")
    lines.append("| variant | " + " | ".join(f"{k.replace('_', ' ')} smooth / grid" for k in SCORES) + " |")
    lines.append("|---|" + "---|" * len(SCORES))
    for label, row in robustness.items():
        lines.append(f"| {label} | " + " | ".join(f"{row['smooth'][k]:.1f} / {row['grid'][k]:.1f}" for k in SCORES)
                     + " |")
    md = "\n".join(lines) + "\n"
    (RESULTS / "data_quality.md").write_text(md)
    print(md)
    print(f"wrote {RESULTS / 'data_quality.json'} and {RESULTS / 'data_quality.md'}; figure {out_dir / 'scores.png'}")


if __name__ == "__main__":
    main()
