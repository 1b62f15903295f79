"""Where and why the cube is lost, pooled over the evaluations of several trainings.

    python benchmarks/failures.py EVAL_DIR... [--what TEXT] --out benchmarks/results/NAME.json
                                  [--figure docs/figures/NAME.png] [--store DEMOS.zarr]

Every EVAL_DIR is one `dpkit eval` folder; each of its policies' episodes get their
failure modes (dpkit.eval.failures). The results file holds the counts per policy and
pooled, and the mean final distance, path lengths and start distance of each mode; the
figure is dpkit's failure figure of the pooled episodes. Both are also split by the
cube's lateral start (bands of y): success, failure modes and the steps successful
episodes took; with ``--store`` beside the expert's demonstrations in the same bands
(how many, how many steps the expert took), to tell a hard region from a thin one.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from dpkit.envs.config import PushCubeConfig
from dpkit.eval.episodes import read_episodes
from dpkit.eval.failures import MODES, classify, failure_modes, plot_failures, start_distance
from dpkit.eval.summary import json_text


def _mean(xs):
    return float(np.mean(xs)) if xs else None


def describe(records: list[dict], env: PushCubeConfig) -> dict:
    modes = failure_modes(records, env.target, env.cube_size)
    grouped: dict[str, list[dict]] = {}
    for r in records:
        mode = None if r.get("success") else classify(r, env.target, env.cube_size)
        if mode is not None:
            grouped.setdefault(mode, []).append(r)
    by_mode = {m: {"episodes": len(rs),
                   "final_dist_m": _mean([r["final_dist"] for r in rs if "final_dist" in r]),
                   "cube_path_m": _mean([r["cube_path"] for r in rs if "cube_path" in r]),
                   "start_dist_m": _mean([start_distance(r, env.target) for r in rs if r.get("start")])}
               for m in MODES if (rs := grouped.get(m))}
    ok = [r for r in records if r.get("success") and r.get("start")]
    return {**(modes or {}), "by_mode": by_mode,
            "success_start_dist_m": _mean([start_distance(r, env.target) for r in ok])}


BANDS = ((-0.35, -0.2), (-0.2, 0.0), (0.0, 0.2), (0.2, 0.35))     # lateral start y [m]


def _band(y: float):
    for lo, hi in BANDS:
        if lo <= y < hi or (hi == BANDS[-1][1] and y == hi):
            return f"[{lo:+.2f}, {hi:+.2f})"
    return "outside"


def by_band(records: list[dict], env: PushCubeConfig, store: Path | None) -> dict:
    out: dict[str, dict] = {}
    for r in records:
        if r.get("start"):
            out.setdefault(_band(r["start"][1]), []).append(r)
    res = {}
    for band, rs in sorted(out.items()):
        ok = [r for r in rs if r["success"]]
        modes = failure_modes(rs, env.target, env.cube_size) or {}
        res[band] = {"episodes": len(rs), "success_rate": len(ok) / len(rs),
                     "steps_success": _mean([r["steps"] for r in ok]), "counts": modes.get("counts")}
    if store:
        from dpkit.data.store import EpisodeStore
        s = EpisodeStore.open(store)
        ends = np.asarray(s.episode_ends)
        first = np.r_[0, ends[:-1]]
        bands = np.array([_band(float(y)) for y in np.asarray(s.array("cube_pose")[:])[first, 1]])
        lengths = ends - first
        for band in set(bands):
            m = bands == band
            res.setdefault(band, {})["expert"] = {"demos": int(m.sum()), "steps_mean": float(lengths[m].mean()),
                                                  "steps_max": int(lengths[m].max())}
    order = [_band(lo) for lo, _ in BANDS] + ["outside"]
    return {band: res[band] for band in order if band in res}


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("evals", nargs="+", type=Path)
    ap.add_argument("--what", default="failure modes")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--figure", type=Path)
    ap.add_argument("--store", type=Path, help="the demonstrations the policies learned from")
    args = ap.parse_args(argv)
    env = PushCubeConfig()
    per, pooled = {}, []
    for d in args.evals:
        summ = json.loads((d / "summary.json").read_text())
        for pol in summ["policies"]:
            recs = read_episodes(d / pol["name"] / "episodes.jsonl")
            if not recs:
                raise SystemExit(f"error: {d / pol['name'] / 'episodes.jsonl'} has no episodes")
            per[f"{d}/{pol['name']}"] = describe(recs, env)
            pooled += recs
    doc = {"what": args.what, "evaluations": [str(d) for d in args.evals], "per_policy": per,
           "pooled": describe(pooled, env), "by_start_y": by_band(pooled, env, args.store),
           "env": {"target": list(env.target), "cube_size": env.cube_size, "max_steps": env.max_steps}}
    if args.figure:
        n, s = len(pooled), sum(r["success"] for r in pooled)
        plot_failures(pooled, env, f"{args.what}: {s}/{n} successful, pooled over {len(per)} evaluation{'s' if len(per) != 1 else ''}",
                      args.figure)
        doc["figure"] = str(args.figure)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json_text(doc) + "\n")
    c = doc["pooled"].get("counts", {})
    print(f"{doc['pooled'].get('failures', 0)} failures of {len(pooled)} episodes: "
          + ", ".join(f"{m} {c[m]}" for m in MODES if c.get(m)))
    for band, b in doc["by_start_y"].items():
        ex = b.get("expert")
        print(f"  start y {band}: {b.get('episodes', 0)} episodes, success {100 * b.get('success_rate', 0):.1f} %, "
              f"steps of successes {b.get('steps_success') or 0:.0f}"
              + (f"; expert: {ex['demos']} demos, {ex['steps_mean']:.0f} steps (max {ex['steps_max']})" if ex else ""))
    return doc


if __name__ == "__main__":
    main()
