"""A distillation table in the layout of the seed's Table 5.4, with the goals checked.

    python benchmarks/distill_table.py TEACHER_RUN/POLICY ROW_RUN/POLICY [...] \
        [--goal 2=0.97 --goal 1=0.90] [--out FILE.json]

The first argument is the reference: the teacher at its full step count (K = 10). Each
further argument is a policy folder of a `dpkit eval` run on the *same* seeded episodes
(the one that holds `episodes.jsonl` and `summary.json`): the teacher at fewer steps,
or a student. For every row it prints success with its Wilson 95 % interval, the share
of the reference's success rate, the paired comparison with the reference on the same
episodes (won by the row only / by the reference only, exact McNemar p), the latency
per chunk (batch 1 and batched), and for a distilled checkpoint its distillation time
as a share of the teacher's training time. A goal `K=F` asks that a distilled row
sampled at K steps reach at least F of the reference's success rate; the table says
met or missed for each such row (the seed's goals: 2 steps ≥ 97 %, 1 step ≥ 90 %).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from dpkit.eval.episodes import episode_successes
from dpkit.stats import paired_comparison

DEFAULT_GOALS = {2: 0.97, 1: 0.90}


def read_row(folder: Path) -> tuple[dict, dict]:
    summary, episodes = folder / "summary.json", folder / "episodes.jsonl"
    for path in (summary, episodes):
        if not path.is_file():
            sys.exit(f"error: {path} not found (give a policy folder of a dpkit eval run)")
    return json.loads(summary.read_text()), episode_successes(episodes)


def parse_goals(items: list[str]) -> dict[int, float]:
    goals = {}
    for item in items:
        k, sep, f = item.partition("=")
        try:
            k_i, f_f = int(k), float(f)
        except ValueError:
            k_i, f_f = 0, 0.0
        if not sep or k_i < 1 or not 0.0 < f_f <= 1.0:
            sys.exit(f"error: --goal {item!r}: want K=FRACTION, e.g. 2=0.97")
        goals[k_i] = f_f
    return goals


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("reference", type=Path, help="the teacher at its full step count")
    ap.add_argument("rows", type=Path, nargs="+")
    ap.add_argument("--goal", action="append", default=[], metavar="K=FRACTION",
                    help="distilled rows at K steps must reach FRACTION of the reference (default 2=0.97, 1=0.90)")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    goals = parse_goals(args.goal) if args.goal else dict(DEFAULT_GOALS)
    ref_summary, ref_eps = read_row(args.reference)
    ref_rate = ref_summary["success_rate"]
    rows = []
    for folder, (s, eps) in [(args.reference, (ref_summary, ref_eps)), *((f, read_row(f)) for f in args.rows)]:
        try:
            pair = paired_comparison(eps, ref_eps)
        except ValueError as e:
            sys.exit(f"error: {folder} vs {args.reference}: {e} (evaluate both with the same --episodes and --seed)")
        dist = s.get("distillation") or None
        row = {
            "name": s["name"], "folder": str(folder), "checkpoint": s.get("checkpoint"), "steps": s.get("steps"),
            "episodes": s["episodes"], "successes": s["successes"], "success_rate": s["success_rate"],
            "ci95": s["ci95"], "of_reference": s["success_rate"] / ref_rate if ref_rate else None,
            "won_by_row_only": pair["a_only"], "won_by_reference_only": pair["b_only"], "p_value": pair["p_value"],
            "latency_batch1_ms": (s.get("latency_batch1_ms") or {}).get("median"),
            "latency_batched_ms": (s.get("latency_ms") or {}).get("median"),
            "distilled": dist is not None,
        }
        if dist:
            row["method"] = dist.get("method")
            row["distill_seconds"] = dist.get("seconds")
            teacher_s = dist.get("teacher_train_seconds")
            row["distill_share_of_teacher_training"] = dist["seconds"] / teacher_s if teacher_s else None
            if row["steps"] in goals:
                row["goal"] = goals[row["steps"]]
                row["goal_met"] = row["of_reference"] is not None and row["of_reference"] >= goals[row["steps"]]
        rows.append(row)
    print(f"reference: {ref_summary['name']} at K = {ref_summary.get('steps')}, "
          f"{ref_summary['successes']}/{ref_summary['episodes']} episodes")
    print("| policy | K | success | of the reference | row only / ref. only, p | latency batch 1 / batched "
          "| distillation time | goal |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        lo, hi = r["ci95"]
        share = f"{100 * r['of_reference']:.1f} %" if r["of_reference"] is not None else "–"
        pair = "–" if r["folder"] == str(args.reference) else \
            f"{r['won_by_row_only']} / {r['won_by_reference_only']}, p = {r['p_value']:.2g}"
        lat = " / ".join(f"{v:.1f}" if v is not None else "–" for v in (r["latency_batch1_ms"], r["latency_batched_ms"]))
        dt = "–"
        if r.get("distill_seconds") is not None:
            dt = f"{r['distill_seconds']:.0f} s"
            if r.get("distill_share_of_teacher_training") is not None:
                dt += f" ({100 * r['distill_share_of_teacher_training']:.0f} %)"
        goal = "–" if "goal" not in r else f"≥ {100 * r['goal']:.0f} %: {'met' if r['goal_met'] else 'missed'}"
        print(f"| {r['name']} | {r['steps']} | {100 * r['success_rate']:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}] "
              f"| {share} | {pair} | {lat} ms | {dt} | {goal} |")
    result = {"reference": str(args.reference), "goals": {str(k): v for k, v in goals.items()}, "rows": rows}
    if args.out:
        args.out.write_text(json.dumps(result, indent=1))
    return result


if __name__ == "__main__":
    main()
