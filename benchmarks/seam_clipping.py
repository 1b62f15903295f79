"""How much of the async seam correction the env's step limit clips away.

    python benchmarks/seam_clipping.py CKPT --steps 10,4,2 --episodes 50 --out DIR
        [--latency_profile rtx3080-seed] [--publish benchmarks/results/seam_clipping.json]

Under async execution with relative EE actions the first fresh action of every chunk carries
the seam correction (planned minus executed, :mod:`dpkit.policy.base`); the env clips each
action's norm to ``max_ee_step`` (0.03 m). This runs the time-critical env (async, the
profile charged per call, workers in this process so the correction can be watched) and
counts, per K, the calls whose corrected first action is longer than the limit, the median
and 90th percentile of the correction's norm, and the mean length the clip takes away
(what ``seam_spread``, the default since stop 41, carries on to the next actions instead;
this runs with it off, to see the clip). Success is printed beside it,
for the record only: 50 episodes do not compare policies.
"""

from __future__ import annotations

import argparse
import json
import platform
from pathlib import Path

import numpy as np

import dpkit.policy.base as base
from dpkit.config import from_dict
from dpkit.envs.config import PushCubeConfig
from dpkit.eval.config import EvalConfig
from dpkit.eval.evaluate import evaluate


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint")
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--steps", default="10,4,2")
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--latency_profile", default="rtx3080-seed")
    ap.add_argument("--publish", type=Path)
    args = ap.parse_args(argv)
    limit = PushCubeConfig().max_ee_step
    seen: list[tuple[float, float]] = []          # (|correction|, |first action + correction|) per call
    plain = base.carry_seam

    def watch(acts, correction, lim):
        seen.append((float(np.linalg.norm(correction)), float(np.linalg.norm(acts[0] + correction))))
        return plain(acts, correction, lim)

    rows = []
    base.carry_seam = watch
    try:
        for k in (int(x) for x in args.steps.split(",")):
            seen.clear()
            s = evaluate(from_dict(EvalConfig, {
                "checkpoints": [args.checkpoint], "steps": [k], "out": str(args.out / f"k{k}"),
                "episodes": args.episodes, "seed": args.seed, "workers": 0, "variant": "time-critical",
                "latency": "profile", "latency_profile": args.latency_profile, "execution": "async",
                "seam_spread": False, "progress": False, "plots": False}))
            corr = np.array([c for c, _ in seen])
            first = np.array([f for _, f in seen])
            over = first > limit
            row = {"steps": k, "calls_corrected": len(seen), "clipped_fraction": float(over.mean()) if len(seen) else 0.0,
                   "correction_m_p50": float(np.median(corr)) if len(seen) else 0.0,
                   "correction_m_p90": float(np.percentile(corr, 90)) if len(seen) else 0.0,
                   "clipped_away_m_mean": float(np.mean(np.maximum(first - limit, 0.0))) if len(seen) else 0.0,
                   "successes": s["policies"][0]["successes"], "episodes": s["policies"][0]["episodes"]}
            rows.append(row)
            print(f"K = {k:<2}  {row['calls_corrected']:>5} corrected calls, {100 * row['clipped_fraction']:5.1f} % "
                  f"clipped; |correction| median {1000 * row['correction_m_p50']:.1f} mm, p90 "
                  f"{1000 * row['correction_m_p90']:.1f} mm; clipped away {1000 * row['clipped_away_m_mean']:.1f} mm "
                  f"per call (success {row['successes']}/{row['episodes']})", flush=True)
    finally:
        base.carry_seam = plain
    result = {"what": "async seam corrections clipped by the env's step limit (time-critical env)",
              "command": "python benchmarks/seam_clipping.py " + " ".join(argv or []),
              "checkpoint": args.checkpoint, "latency_profile": args.latency_profile, "seed": args.seed,
              "max_ee_step_m": limit, "machine": platform.machine() + " " + platform.processor(), "rows": rows}
    args.out.mkdir(parents=True, exist_ok=True)
    text = json.dumps(result, indent=1)
    (args.out / "seam_clipping.json").write_text(text)
    if args.publish:
        args.publish.write_text(text)
    return result


if __name__ == "__main__":
    import sys
    main(sys.argv[1:])
