"""dpkit's default recipe against LeRobot 0.6.1's DiffusionPolicy on the same store (issue 33).

    python benchmarks/peer_lerobot.py run   STORE.zarr RUNS/peer [--seeds 0 1 2] [--episodes 200] \
        [--state KEYS --env-state KEYS]       # the last two for a dpkit record-gym store
        [--rgb]                               # the RGB camera + EE position (dpkit's image policy)
    python benchmarks/peer_lerobot.py table RUNS/peer --dpkit RUNS/i27 [--dpkit-variant rel-x0] \
        [--out benchmarks/results/peer_lerobot.json]

``run`` does, skipping what is done: the store as a LeRobot v3 dataset with the features dpkit's
tiny state policy sees (benchmarks/peer/export_store.py); one LeRobot training per seed in
LeRobot's own venv at dpkit's tiny size and budget (benchmarks/peer/train_lerobot.sh); each
served through dpkit's adapter and evaluated by ``dpkit eval --remote`` on the seeded episodes
dpkit's own trainings were evaluated on (benchmarks/peer/eval_lerobot.sh). The dpkit side is
``experiments/defaults-ablation.sh`` (its ``rel-x0-s<seed>`` trainings and ``ev-rel-x0-s<seed>``
evaluations: the default recipe, same store, same episodes).

``table`` writes per side the success of each training seed, mean ± sd, the pooled Wilson
interval, training wall-clock and samples/s, and the exact McNemar test on the shared
(seed, episode) pairs. Set LEROBOT_BIN to LeRobot's venv ``bin`` (default /work/lerobot-venv/bin).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import statistics
import subprocess
import sys
from pathlib import Path

from dpkit.eval.episodes import episode_successes, read_episodes
from dpkit.stats import paired_comparison, wilson_interval

HERE = Path(__file__).resolve().parent
BIN = Path(os.environ.get("LEROBOT_BIN", "/work/lerobot-venv/bin"))


def sh(*cmd: str) -> None:
    print("+", " ".join(cmd), flush=True)
    subprocess.run(cmd, check=True)


def run(args) -> None:
    data = args.root / f"{Path(args.store).stem}-lerobot{'-rgb' if args.rgb else ''}"
    if not (data / "meta" / "info.json").is_file():
        extra = ["--state", args.state, "--env-state", args.env_state] if args.state else []
        extra += ["--rgb"] if args.rgb else []
        sh(sys.executable, str(HERE / "peer" / "export_store.py"), args.store, str(data), *extra)
    for seed in args.seeds:
        run_dir = args.root / f"lr-s{seed}"
        if not (run_dir / "train_time.json").is_file():
            sh("bash", str(HERE / "peer" / "train_lerobot.sh"), str(data), str(run_dir), str(seed), str(BIN))
        ev = args.root / f"ev-lr-s{seed}"
        if not (ev / "summary.json").is_file():
            sh("bash", str(HERE / "peer" / "eval_lerobot.sh"), str(run_dir), str(data), str(ev),
               str(args.episodes), str(args.eval_seed))


def _side(evals: dict[int, Path], train_s: dict[int, float | None], samples: int) -> dict:
    rates, succ, n, returns = {}, 0, 0, []
    for seed, ev in sorted(evals.items()):
        pol = json.loads((ev / "summary.json").read_text())["policies"][0]
        rates[seed] = pol["success_rate"]
        succ, n = succ + pol["successes"], n + pol["episodes"]
        returns += [e["return"] for e in read_episodes(ev / pol["name"] / "episodes.jsonl") if "return" in e]
    row = {"seeds": sorted(evals), "per_seed": rates, "mean": statistics.mean(rates.values()),
           "sd": statistics.stdev(rates.values()) if len(rates) > 1 else None,
           "pooled": {"successes": succ, "episodes": n, "ci95": list(wilson_interval(succ, n))},
           "train_seconds": train_s,
           "samples_per_s": {s: samples / t if t else None for s, t in train_s.items()}}
    if returns:                                     # a gymnasium env: the episodes' returns, pooled
        row["mean_return"] = statistics.mean(returns)
    return row


def _episodes(ev: Path) -> dict:
    pol = json.loads((ev / "summary.json").read_text())["policies"][0]
    return episode_successes(ev / pol["name"] / "episodes.jsonl")


def table(args) -> dict:
    lr_evals = {int(m.group(1)): p for p in sorted(args.root.glob("ev-lr-s*"))
                if (m := re.fullmatch(r"ev-lr-s(\d+)", p.name)) and (p / "summary.json").is_file()}
    dp_evals = {s: args.dpkit / f"ev-{args.dpkit_variant}-s{s}" for s in lr_evals
                if (args.dpkit / f"ev-{args.dpkit_variant}-s{s}" / "summary.json").is_file()}
    if not lr_evals or not dp_evals:
        raise SystemExit(f"error: no evaluated seeds in {args.root} (ev-lr-s*) and {args.dpkit}")
    lr_train = {s: json.loads((args.root / f"lr-s{s}" / "train_time.json").read_text()) for s in lr_evals}
    steps, batch = next(iter(lr_train.values()))["steps"], next(iter(lr_train.values()))["batch"]
    dp_train = {s: json.loads((ev / "summary.json").read_text())["policies"][0].get("train_seconds")
                for s, ev in dp_evals.items()}
    shared = sorted(set(lr_evals) & set(dp_evals))
    a = {(s, *k): v for s in shared for k, v in _episodes(dp_evals[s]).items()}
    b = {(s, *k): v for s in shared for k, v in _episodes(lr_evals[s]).items()}
    out = {"store": args.store_name, "steps": steps, "batch": batch,
           "dpkit": {"variant": args.dpkit_variant, **_side(dp_evals, dp_train, steps * batch)},
           "lerobot": {"version": "0.6.1", **_side(lr_evals, {s: t["wall_s"] for s, t in lr_train.items()},
                                                     steps * batch)},
           "paired_dpkit_vs_lerobot": {"seeds": shared, **paired_comparison(a, b)},
           "variants": [],
           "notes": args.note, "python": platform.python_version()}
    for spec in args.variant:                      # NAME=LABEL: LeRobot runs lr<NAME>-s<seed>, ev-<NAME>-s<seed>
        name, label = spec.split("=", 1)
        evals = {int(m.group(1)): p for p in sorted(args.root.glob(f"ev-{name}-s*"))
                 if (m := re.fullmatch(rf"ev-{re.escape(name)}-s(\d+)", p.name)) and (p / "summary.json").is_file()}
        times = {s: json.loads((args.root / f"{name}-s{s}" / "train_time.json").read_text()) for s in evals}
        row = {"name": name, "label": label, "extra_flags": next(iter(times.values())).get("extra_flags"),
               **_side(evals, {s: t["wall_s"] for s, t in times.items()}, steps * batch)}
        va = {(s, *k): v for s in evals if s in dp_evals for k, v in _episodes(dp_evals[s]).items()}
        vb = {(s, *k): v for s in evals if s in dp_evals for k, v in _episodes(evals[s]).items()}
        row["paired_dpkit_vs_this"] = paired_comparison(va, vb)
        out["variants"].append(row)
        pair = row["paired_dpkit_vs_this"]
        print(f"variant {label}: " + " / ".join(f"{100 * v:.1f}" for v in row["per_seed"].values())
              + f" (dpkit only {pair['a_only']}, this only {pair['b_only']})")
    for side in ("dpkit", "lerobot"):
        r = out[side]
        sps = [v for v in r["samples_per_s"].values() if v]
        print(f"{side:8s} " + " / ".join(f"{100 * v:.1f}" for v in r["per_seed"].values())
              + f" -> {100 * r['mean']:.1f} % (pooled {r['pooled']['successes']}/{r['pooled']['episodes']}, "
              f"[{100 * r['pooled']['ci95'][0]:.1f}, {100 * r['pooled']['ci95'][1]:.1f}]), "
              f"train {statistics.mean(t for t in r['train_seconds'].values() if t):.0f} s, "
              f"{statistics.mean(sps):.0f} samples/s")
    p = out["paired_dpkit_vs_lerobot"]
    print(f"paired: dpkit only {p['a_only']}, LeRobot only {p['b_only']}, p = {p['p_value']:.2g}")
    if args.out:
        args.out.write_text(json.dumps(out, indent=1))
        print("wrote", args.out)
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("store")
    r.add_argument("root", type=Path)
    r.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    r.add_argument("--episodes", type=int, default=200)
    r.add_argument("--eval-seed", type=int, default=1000)
    r.add_argument("--state", default="", help="a record-gym store: its keys of observation.state (export_store.py)")
    r.add_argument("--env-state", default="", help="a record-gym store: its keys of observation.environment_state")
    r.add_argument("--rgb", action="store_true", help="a push-cube store with RGB images: train on the camera")
    t = sub.add_parser("table")
    t.add_argument("root", type=Path)
    t.add_argument("--dpkit", type=Path, required=True)
    t.add_argument("--dpkit-variant", default="rel-x0")
    t.add_argument("--store-name", default="push-cube smooth, 100 demos (runs/i27/demos100.zarr)")
    t.add_argument("--note", default="")
    t.add_argument("--variant", action="append", default=[], metavar="NAME=LABEL",
                   help="LeRobot runs NAME-s<seed> with evaluations ev-NAME-s<seed> (another recipe)")
    t.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    run(args) if args.cmd == "run" else table(args)


if __name__ == "__main__":
    main()
