"""Sync vs asynchronous execution vs real-time chunking on the same seeded episodes.

    python benchmarks/execution_modes.py CKPT[@K] [CKPT[@K] ...] --out DIR [--episodes 200]
        [--latency_profile rtx3080-seed | --fixed_latency_s S] [--time_limit_s 5]
        [--modes sync,async,rtc[,async-one,rtc-one,async-plain,rtc-plain]] [--publish benchmarks/results/execution_modes.json]

Every policy runs the time-critical env (``--env time-critical``) with each call charged
by a latency profile (a + b * NFE: every policy pays for its own steps), once per
execution mode, on the same episodes (``--seed``). Prints and writes per policy and mode
the successes, the Wilson interval, seconds held per episode, and the exact McNemar p of
each mode against ``sync`` on the shared episodes (docs/realtime.md). ``async`` and ``rtc``
are dpkit's defaults (the seam correction spread past the env's step limit); ``-one`` puts the
whole correction on the first fresh action, as up to stop 40 (``seam_spread: false``);
``-plain`` runs dpkit's execution up to stop 38: no seam correction of relative actions
(``reanchor: false``), and rtc's committed positions set to their targets
(``rtc_finish: committed``). ``--fixed_latency_s`` charges every call the same seconds instead.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

from dpkit.config import from_dict
from dpkit.eval.config import EvalConfig
from dpkit.eval.episodes import episode_successes
from dpkit.eval.evaluate import evaluate
from dpkit.stats import paired_comparison

MODES = ("sync", "async", "rtc", "async-one", "rtc-one", "async-plain", "rtc-plain")   # docstring


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoints", nargs="+")
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--episodes", type=int, default=200)
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--latency_profile", default="rtx3080-seed")
    ap.add_argument("--fixed_latency_s", type=float, default=0.0)
    ap.add_argument("--time_limit_s", type=float, default=5.0)
    ap.add_argument("--modes", default="sync,async,rtc")
    ap.add_argument("--publish", type=Path)
    args = ap.parse_args(argv)
    modes = args.modes.split(",")
    bad = [m for m in modes if m not in MODES]
    if bad:
        raise SystemExit(f"error: unknown mode {bad[0]!r} (known: {', '.join(MODES)})")
    rows = []
    for spec in args.checkpoints:
        ckpt, _, k = spec.partition("@")
        name = Path(ckpt).name + (f"-k{k}" if k else "")
        succ = {}
        for mode in modes:
            out = args.out / f"{name}-{mode}"
            t0 = time.perf_counter()
            execution, _, tail = mode.partition("-")
            plain, one = tail == "plain", tail == "one"
            latency = ({"latency": "fixed", "fixed_latency_s": args.fixed_latency_s} if args.fixed_latency_s > 0
                       else {"latency": "profile", "latency_profile": args.latency_profile})
            s = evaluate(from_dict(EvalConfig, {
                "checkpoints": [ckpt], "steps": [int(k)] if k else [], "out": str(out), "episodes": args.episodes,
                "seed": args.seed, "workers": args.workers, "variant": "time-critical", **latency,
                "execution": execution, "reanchor": not plain, "seam_spread": not (plain or one), "rtc_finish": "committed" if plain else "none",
                "names": [name], "env_overrides": {"time_limit_s": args.time_limit_s}, "progress": False,
                "plots": False}))
            pol = s["policies"][0]
            succ[mode] = episode_successes(out / name / "episodes.jsonl")
            row = {"policy": name, "checkpoint": ckpt, "steps": pol["steps"], "execution": mode,
                   "episodes": pol["episodes"], "successes": pol["successes"], "success_rate": pol["success_rate"],
                   "ci95": pol["ci95"], "held_s_per_episode": pol["held_s"], "episode_sim_s": pol["episode_sim_s"],
                   "nfe_per_call": pol["nfe_per_call"], "eval_seconds": time.perf_counter() - t0}
            if mode != modes[0]:
                row["vs_" + modes[0]] = paired_comparison(succ[mode], succ[modes[0]])
            rows.append(row)
            lo, hi = pol["ci95"]
            print(f"{name:<24} {mode:<6} {pol['successes']:>4}/{pol['episodes']} = {100 * pol['success_rate']:5.1f} % "
                  f"[{100 * lo:.1f}, {100 * hi:.1f}]  held {pol['held_s']:.2f} s/episode"
                  + (f"  p vs {modes[0]} {row['vs_' + modes[0]]['p_value']:.3g}" if mode != modes[0] else ""),
                  flush=True)
    result = {"what": "execution modes on the time-critical env, latency profile charged per call",
              "command": "python benchmarks/execution_modes.py " + " ".join(argv or []),
              "latency_profile": None if args.fixed_latency_s > 0 else args.latency_profile,
              "fixed_latency_s": args.fixed_latency_s or None, "time_limit_s": args.time_limit_s, "seed": args.seed,
              "machine": platform.machine() + " " + platform.processor(), "rows": rows}
    args.out.mkdir(parents=True, exist_ok=True)
    text = json.dumps(result, indent=1)
    (args.out / "execution_modes.json").write_text(text)
    if args.publish:
        args.publish.write_text(text)
    return result


if __name__ == "__main__":
    import sys
    main(sys.argv[1:])
