"""Issue 27's ablation of the default recipe: one table from the evaluation folders.

    python benchmarks/defaults_ablation.py RUNS_DIR [--baseline abs-eps] [--only REGEX] [--what TEXT]
                                           [--out benchmarks/results/defaults_ablation.json]

RUNS_DIR holds one `dpkit eval` folder per training, ``ev-<variant>-s<seed>`` (made by
``experiments/defaults-ablation.sh``: every variant trained on one store with the same
command apart from its flags, evaluated on the same seeded episodes). Per variant: the
success of each training seed, mean ± sd over seeds, the pooled Wilson interval, and the
exact McNemar p against the baseline on the episodes of the seeds both have (pooled over
those seeds: the pairs are (seed, episode)).
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
from pathlib import Path

from dpkit.eval.episodes import episode_successes
from dpkit.stats import paired_comparison, wilson_interval


def collect(root: Path) -> dict[str, dict[int, dict]]:
    out: dict[str, dict[int, dict]] = {}
    for summ in sorted(root.glob("ev-*/summary.json")):
        m = re.fullmatch(r"ev-(.+)-s(\d+)", summ.parent.name)
        if not m:
            continue
        pol = json.loads(summ.read_text())["policies"][0]
        eps = episode_successes(summ.parent / pol["name"] / "episodes.jsonl")
        out.setdefault(m.group(1), {})[int(m.group(2))] = {"summary": pol, "episodes": eps}
    return out


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("root", type=Path)
    ap.add_argument("--baseline", default="abs-eps")
    ap.add_argument("--only", default="", help="a regular expression the variants must match in full")
    ap.add_argument("--what", default="issue 27: ablation of the default recipe, tiny state policy, K = 10")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    runs = collect(args.root)
    if args.only:
        runs = {k: v for k, v in runs.items() if re.fullmatch(args.only, k)}
    if args.baseline not in runs:
        raise SystemExit(f"error: no ev-{args.baseline}-s* folders in {args.root}")
    rows = []
    for variant, seeds in sorted(runs.items(), key=lambda kv: kv[0] != args.baseline):
        rates = {s: r["summary"]["success_rate"] for s, r in sorted(seeds.items())}
        succ = sum(r["summary"]["successes"] for r in seeds.values())
        n = sum(r["summary"]["episodes"] for r in seeds.values())
        row = {"variant": variant, "seeds": sorted(seeds), "per_seed": rates,
               "mean": statistics.mean(rates.values()),
               "sd": statistics.stdev(rates.values()) if len(rates) > 1 else None,
               "spread": max(rates.values()) - min(rates.values()),
               "pooled": {"successes": succ, "episodes": n, "ci95": list(wilson_interval(succ, n))},
               "train_seconds": {s: r["summary"].get("train_seconds") for s, r in sorted(seeds.items())}}
        distill_s = {s: (r["summary"].get("distillation") or {}).get("seconds") for s, r in sorted(seeds.items())}
        if any(v is not None for v in distill_s.values()):     # a student: what its distillation took
            row["distill_seconds"] = distill_s
        modes = {s: (r["summary"].get("failure_modes") or {}).get("counts") for s, r in sorted(seeds.items())}
        if all(modes.values()):                                # where and why the episodes failed, per seed
            row["failure_modes"] = modes
        if variant != args.baseline:
            shared = sorted(set(seeds) & set(runs[args.baseline]))
            a = {(s, *k): v for s in shared for k, v in seeds[s]["episodes"].items()}
            b = {(s, *k): v for s in shared for k, v in runs[args.baseline][s]["episodes"].items()}
            if shared and set(a) == set(b):
                row["vs_baseline"] = {"seeds": shared, **paired_comparison(a, b)}
        rows.append(row)
    print(f"| variant | seeds | success per seed | mean ± sd | pooled [95 % CI] | vs {args.baseline} (McNemar p) |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        per = ", ".join(f"{100 * v:.1f}" for v in r["per_seed"].values())
        sd = f" ± {100 * r['sd']:.1f}" if r["sd"] is not None else ""
        lo, hi = r["pooled"]["ci95"]
        vs = r.get("vs_baseline")
        vs_text = f"+{vs['a_only']} / −{vs['b_only']}, p = {vs['p_value']:.2g}" if vs else "—"
        print(f"| {r['variant']} | {len(r['seeds'])} | {per} | {100 * r['mean']:.1f}{sd} | "
              f"{100 * r['pooled']['successes'] / r['pooled']['episodes']:.1f} [{100 * lo:.1f}, {100 * hi:.1f}] | {vs_text} |")
    result = {"what": args.what,
              "root": str(args.root), "baseline": args.baseline, "rows": rows}
    if args.out:
        args.out.write_text(json.dumps(result, indent=1))
    return result


if __name__ == "__main__":
    import sys
    main(sys.argv[1:])
