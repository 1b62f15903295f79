"""Mixed precision's effect on success, measured: the same policies on the same seeded
episodes at fp32, bf16 and fp16 (``dpkit eval --precision``), paired.

    python benchmarks/precision.py CKPT[@K] [CKPT[@K] ...] --out runs/precision
        [--episodes 500] [--workers 2] [--precisions fp32,bf16,fp16] [--publish benchmarks/results/precision.json]

Per policy and precision: successes, the Wilson interval, the median chunk latency of the
evaluation's calls, and against fp32 the episodes each wins alone with McNemar's exact p.
One evaluation per precision, all on the same ``--seed`` (and so the same episodes and noise).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from dpkit.eval.episodes import episode_successes
from dpkit.provenance import versions
from dpkit.stats import paired_comparison


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("checkpoints", nargs="+", help="CKPT or CKPT@K (K denoising steps; default the policy's)")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--names", default="", help="comma-separated, one per checkpoint")
    ap.add_argument("--episodes", type=int, default=500)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--precisions", default="fp32,bf16,fp16")
    ap.add_argument("--publish", type=Path, default=None)
    a = ap.parse_args(argv)
    precisions = a.precisions.split(",")
    if precisions[0] != "fp32":
        raise SystemExit("--precisions must start with fp32 (the reference)")
    names = a.names.split(",") if a.names else [Path(c.split("@")[0]).name or "policy" for c in a.checkpoints]
    if len(names) != len(a.checkpoints) or len(set(names)) != len(names):
        raise SystemExit("--names: one distinct name per checkpoint")
    from dpkit.cli.main import main as dpkit
    for prec in precisions:
        argv_e = ["eval", *a.checkpoints, "--names", ",".join(names), "--out", str(a.out / prec),
                  "--episodes", str(a.episodes), "--seed", str(a.seed), "--workers", str(a.workers),
                  "--precision", prec, "--device", "cpu", "--plots", "false"]
        print(f"== {prec}: dpkit " + " ".join(argv_e), flush=True)
        try:
            dpkit(argv_e)
        except SystemExit as e:
            if e.code:
                raise
    rows = []
    for name in names:
        ref = episode_successes(a.out / "fp32" / name / "episodes.jsonl")
        for prec in precisions:
            s = json.loads((a.out / prec / name / "summary.json").read_text())
            row = {"policy": name, "checkpoint": s["checkpoint"], "steps": s["steps"], "precision": prec,
                   "episodes": s["episodes"], "successes": s["successes"], "success_rate": s["success_rate"],
                   "ci95": s["ci95"], "latency_ms_median": (s.get("latency_ms") or {}).get("median"),
                   "latency_batch1_ms_median": (s.get("latency_batch1_ms") or {}).get("median")}
            if prec != "fp32":
                row["vs_fp32"] = paired_comparison(episode_successes(a.out / prec / name / "episodes.jsonl"), ref)
            rows.append(row)
            p = row.get("vs_fp32") or {}
            b1 = row["latency_batch1_ms_median"]
            print(f"{name:20s} {prec}: {row['successes']}/{row['episodes']} = {100 * row['success_rate']:.1f} % "
                  f"[{100 * row['ci95'][0]:.1f}, {100 * row['ci95'][1]:.1f}]; batch-1 chunk "
                  + (f"{b1:.2f} ms" if b1 is not None else "not measured (resumed)")
                  + (f"; vs fp32: {p.get('a_only')} won alone, {p.get('b_only')} lost alone, p = {p.get('p_value'):.3g}"
                     if p else ""), flush=True)
    doc = {"what": "mixed precision (torch.autocast) against fp32 on the same seeded episodes, paired",
           "command": "python " + " ".join([sys.argv[0], *(argv if argv is not None else sys.argv[1:])]),
           "episodes": a.episodes, "seed": a.seed, "device": "cpu", "rows": rows, "versions": versions()}
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "precision.json").write_text(json.dumps(doc, indent=1) + "\n")
    if a.publish:
        a.publish.parent.mkdir(parents=True, exist_ok=True)
        a.publish.write_text(json.dumps(doc, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
