"""Issue 5 acceptance: the same evaluation with 1 and 2 workers.

    python benchmarks/eval_scaling.py POLICY [--episodes 1000] [--steps 10] [--out benchmarks/results/eval_scaling.json]

Runs ``dpkit eval`` twice on the same seeded episodes, with ``--workers 1`` and
``--workers 2``, and reports the wall times, the speed-up, whether every
episode's result (success, steps, final distance, trajectory) is identical, and
the half-width of the success rate's 95 % interval.
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
import time
from pathlib import Path

from dpkit.eval.config import EvalConfig
from dpkit.eval.evaluate import evaluate


def episodes(out: Path, name: str) -> dict:
    rows = [json.loads(line) for line in (out / name / "episodes.jsonl").read_text().splitlines()]
    return {r["episode"]: (r["success"], r["steps"], r["final_dist"], r.get("trajectory")) for r in rows}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("policy")
    ap.add_argument("--episodes", type=int, default=1000)
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--group", type=int, default=8)
    ap.add_argument("--seed", type=int, default=123)
    ap.add_argument("--out", default="benchmarks/results/eval_scaling.json")
    ap.add_argument("--keep", default="", help="keep the evaluation directories here")
    args = ap.parse_args()
    root = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="dpkit-scaling-"))
    runs = {}
    try:
        for workers in (1, 2):
            out = root / f"w{workers}"
            cfg = EvalConfig(checkpoints=[args.policy], out=str(out), episodes=args.episodes, steps=[args.steps],
                             seed=args.seed, workers=workers, group=args.group, names=["policy"])
            t = time.perf_counter()
            summary = evaluate(cfg)
            wall = time.perf_counter() - t
            p = summary["policies"][0]
            runs[workers] = {"wall_s": wall, "success_rate": p["success_rate"], "ci95": p["ci95"],
                             "successes": p["successes"], "latency_ms": p["latency_ms"],
                             "steps_per_second": p["steps_per_second"], "episodes": episodes(out, "policy")}
            print(f"workers {workers}: {wall:.0f} s, success {100 * p['success_rate']:.1f} % "
                  f"[{100 * p['ci95'][0]:.1f}, {100 * p['ci95'][1]:.1f}]", flush=True)
        identical = runs[1]["episodes"] == runs[2]["episodes"]
        lo, hi = runs[1]["ci95"]
        res = {"policy": args.policy, "episodes": args.episodes, "steps": args.steps, "group": args.group,
               "wall_s": {w: round(r["wall_s"], 1) for w, r in runs.items()},
               "speedup": runs[1]["wall_s"] / runs[2]["wall_s"], "identical_results": identical,
               "success_rate": runs[1]["success_rate"], "ci95": [lo, hi], "ci95_half_width": (hi - lo) / 2,
               "latency_ms": {w: r["latency_ms"] for w, r in runs.items()}}
        print(f"speed-up {res['speedup']:.2f}x, identical per-episode results: {identical}, "
              f"CI half-width {100 * res['ci95_half_width']:.1f} points")
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(res, indent=1))
        print(f"wrote {args.out}")
    finally:
        if not args.keep:
            shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
