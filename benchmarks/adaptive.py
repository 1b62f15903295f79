"""Adaptive vs fixed-K inference, read from finished evaluations (issue 7).

For each evaluated policy (a folder with ``episodes.jsonl``, as ``dpkit eval``
writes) this gives: success with a Wilson 95 % interval, mean network evaluations
per chunk, success of the episodes whose cube starts inside ``--box`` (the gap of a
thinned store) and outside it, the mean criticality of the calls of successful and of
failed episodes, and the share of calls per K. It evaluates nothing itself, so it
runs in a second; the evaluations it reads are listed in docs/adaptive.md.

    python benchmarks/adaptive.py runs/adapt/eval-thin-k5/thinned-teacher-k5 runs/adapt/eval-thin-cov/thin-cov \\
        --box 0.28,0.40,0.12,0.30 --out benchmarks/results/adaptive.json
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path

import numpy as np

from dpkit.data.quality import inside_box
from dpkit.stats import wilson_interval


def _rate(succ: list[bool]) -> dict:
    n, k = len(succ), int(sum(succ))
    lo, hi = wilson_interval(k, n) if n else (float("nan"), float("nan"))
    return {"n": n, "successes": k, "rate": k / n if n else float("nan"), "ci95": [lo, hi]}


def summarise(folder: Path, box=None) -> dict:
    path = folder / "episodes.jsonl"
    if not path.exists():
        raise SystemExit(f"benchmarks/adaptive.py: error: {path} not found (run dpkit eval first)")
    eps = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    out = {"policy": folder.name, "path": str(folder), "all": _rate([e["success"] for e in eps]),
           "nfe_per_call": float(sum(e["nfe"] for e in eps) / max(1, sum(e["calls"] for e in eps)))}
    if box is not None:
        inside = inside_box([e["start"] for e in eps], box)
        out["in_box"] = _rate([e["success"] for e, i in zip(eps, inside) if i])
        out["outside_box"] = _rate([e["success"] for e, i in zip(eps, inside) if not i])
    logs = [(e["success"], c) for e in eps for c in e.get("call_log", []) if "criticality" in c]
    if logs:
        crit = {s: [c["criticality"] for ok, c in logs if ok == s] for s in (True, False)}
        out["criticality_mean"] = {"success": float(np.mean(crit[True])) if crit[True] else None,
                                   "failure": float(np.mean(crit[False])) if crit[False] else None}
        ks = Counter(int(c["steps"]) for _, c in logs)
        out["calls_per_k"] = {str(k): ks[k] for k in sorted(ks)}
        speeds = [c.get("speed", 1.0) for _, c in logs]
        out["mean_speed"] = float(np.mean(speeds))
    return out


def _num(v) -> str:
    return "-" if v is None else f"{v:.3f}"


def _pct(r: dict) -> str:
    return f"{100 * r['rate']:.1f} % [{100 * r['ci95'][0]:.1f}, {100 * r['ci95'][1]:.1f}] (n={r['n']})"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("evals", nargs="+", help="policy folders of dpkit eval outputs (with episodes.jsonl)")
    ap.add_argument("--box", default="", help="x_min,x_max,y_min,y_max of the start-region gap")
    ap.add_argument("--out", default="", help="JSON file for the results")
    args = ap.parse_args(argv)
    box = tuple(float(v) for v in args.box.split(",")) if args.box else None
    if box is not None and len(box) != 4:
        ap.error("--box takes four numbers: x_min,x_max,y_min,y_max")
    rows = [summarise(Path(p), box) for p in args.evals]
    for r in rows:
        line = f"{r['policy']:<28} nfe {r['nfe_per_call']:5.2f}  all {_pct(r['all'])}"
        if box is not None:
            line += f"  gap {_pct(r['in_box'])}  outside {_pct(r['outside_box'])}"
        if "criticality_mean" in r:
            cm = r["criticality_mean"]
            line += (f"  c(success) {_num(cm['success'])} c(failure) {_num(cm['failure'])}"
                     f"  K {r['calls_per_k']}  speed {r['mean_speed']:.2f}")
        print(line)
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps({"box": box, "policies": rows}, indent=1))
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
