"""Do the data-quality scores predict success? Rank correlations and the scatter figure.

Reads the results files of experiments/quality-study.yaml (one per training seed) and writes
the per-store table, Spearman's rho of each score (and of the number of demonstrations)
against the mean success, with bootstrap intervals and permutation p-values
(dpkit.data.quality.study), to a JSON file, and the scatter figure:

    python benchmarks/quality_vs_success.py benchmarks/results/quality-study-small.json \\
        benchmarks/results/quality-study-small-seed1.json \\
        --out benchmarks/results/quality_vs_success.json --figure docs/figures/quality_vs_success.png
"""

from __future__ import annotations

import argparse
import json
import sys

from dpkit.config import DpkitError
from dpkit.data.quality.study import load, scatter, study


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", nargs="+", help="quality-study results files, one per training seed")
    ap.add_argument("--out", default="benchmarks/results/quality_vs_success.json")
    ap.add_argument("--figure", default="docs/figures/quality_vs_success.png")
    ap.add_argument("--draws", type=int, default=10_000)
    args = ap.parse_args(argv)
    try:
        result = study(load(args.results), draws=args.draws)
    except DpkitError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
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
    print(f"wrote {args.out}" + (f" and {args.figure}" if args.figure else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
