"""Do the data-quality scores predict success? Rank correlations and the scatter figure.

Reads the results files of experiments/quality-study.yaml (one per training seed) and writes
the per-store table, Spearman's rho of each score (and of the number of demonstrations)
against the mean success, with bootstrap intervals and permutation p-values
(dpkit.data.quality.study), to a JSON file, and the scatter figure:

    python benchmarks/quality_vs_success.py benchmarks/results/quality-study-small.json \\
        benchmarks/results/quality-study-small-seed1.json \\
        --out benchmarks/results/quality_vs_success.json --figure docs/figures/quality_vs_success.png \
        --runs runs/quality-study-small runs/quality-study-small-seed1 --split-y 0.10

(--runs/--split-y: each store's success for the starts inside and outside the `smooth-hole`
store's gap, from the episodes of the run folders.)
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from dpkit.config import DpkitError
from dpkit.data.quality.study import load, scatter, study
from dpkit.eval.episodes import read_episodes


def start_split(runs: list[str], y: float, stores: list[str]) -> dict:
    """Per store, successes / episodes for the episodes whose cube started at y >= ``y`` and below it."""
    out = {}
    for name in stores:
        cell = {"from_y": [0, 0], "below_y": [0, 0]}
        for run in runs:
            path = Path(run) / "k10" / name / "episodes.jsonl"
            if not path.is_file():
                raise FileNotFoundError(path)
            for r in read_episodes(path):
                c = cell["from_y" if r["start"][1] >= y else "below_y"]
                c[0] += bool(r["success"])
                c[1] += 1
        out[name] = cell
    return {"y": y, "runs": list(runs), "stores": out}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", nargs="+", help="quality-study results files, one per training seed")
    ap.add_argument("--out", default="benchmarks/results/quality_vs_success.json")
    ap.add_argument("--figure", default="docs/figures/quality_vs_success.png")
    ap.add_argument("--draws", type=int, default=10_000)
    ap.add_argument("--runs", nargs="*", default=[],
                    help="the experiment folders of the results files (same order): with --split-y, each "
                         "store's success is split by where the cube started (read from k10/<store>/episodes.jsonl)")
    ap.add_argument("--split-y", type=float, default=None)
    ap.add_argument("--first-episode", type=int, default=0,
                    help="only the evaluation episodes from this index on: the held-out starts when the "
                         "evaluation shared the recordings' seed (benchmarks/heldout.py)")
    args = ap.parse_args(argv)
    try:
        result = study(load(args.results, first_episode=args.first_episode), draws=args.draws)
    except DpkitError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.split_y is not None:
        if len(args.runs) != len(args.results):
            print("error: --split-y needs one --runs folder per results file", file=sys.stderr)
            return 2
        result["start_split"] = start_split(args.runs, args.split_y, [r["store"] for r in result["stores"]])
    result["inputs"] = list(args.results)
    result["command"] = "python benchmarks/quality_vs_success.py " + " ".join(argv if argv is not None else sys.argv[1:])
    with open(args.out, "w") as f:
        json.dump(result, f, indent=1)
    if args.figure:
        scatter(result, args.figure)
    for row in sorted(result["stores"], key=lambda r: -r["success_mean"]):
        print(f"{row['store']:<14} demos {row['demos']:>3}  " + "  ".join(f"{k[:6]} {row[k]:5.1f}" for k in
              ("smoothness", "coverage", "diversity", "error_handling"))
              + f"  success {100 * row['success_mean']:5.1f} %")
    for key, c in result["correlations"].items():
        if c["rho"] is None:
            print(f"rho({key}, success): undefined, every store has the same {key}")
            continue
        print(f"rho({key}, success) = {c['rho']:+.2f} [{c['ci95'][0]:+.2f}, {c['ci95'][1]:+.2f}], "
              f"permutation p = {c['p_permutation']:.3g}")
    for name, c in (result.get("start_split") or {}).get("stores", {}).items():
        print(f"{name:<14} starts y >= {args.split_y}: {c['from_y'][0]}/{c['from_y'][1]}, "
              f"below: {c['below_y'][0]}/{c['below_y'][1]}")
    print(f"wrote {args.out}" + (f" and {args.figure}" if args.figure else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
