"""Issue 32: what ``dpkit eval --videos N`` costs in wall time.

    python benchmarks/video_overhead.py POLICY [--episodes 40] [--videos 4] [--every 1,2] \
        [--out benchmarks/results/video_overhead.json]

Runs the same seeded evaluation one after another: without videos, with ``--videos N``
at each ``--video_every`` asked for, and without videos again (the two baselines show
how much the machine's load drifted). Videos cost a fixed amount (their frames), so
the overhead at E episodes is extrapolated as ``extra_s / (baseline_s * E / episodes)``;
the startup (workers, policy loading, batch-1 latency) is in every run and is not
counted as episodes' time, which makes the extrapolation conservative. On a loaded
machine the difference of two wall times drifts with the load, so the videos' own cost
(render and encode seconds, timed in the worker: ``episode-XXXX.json``) is extrapolated
the same way beside it.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import time
from pathlib import Path

from dpkit.eval.config import EvalConfig
from dpkit.eval.evaluate import evaluate
from dpkit.eval.video import read_frames, videos_in


def run(policy: str, out: Path, episodes: int, seed: int, videos: int = 0, every: int = 1) -> dict:
    cfg = EvalConfig(checkpoints=[policy], out=str(out), episodes=episodes, seed=seed, workers=1,
                     names=["policy"], progress=False, plots=False, videos=videos, video_every=every)
    t = time.perf_counter()
    summary = evaluate(cfg)
    wall = time.perf_counter() - t
    p = summary["policies"][0]
    files = videos_in(out / "policy" / "videos")
    frames = sum(len(read_frames(f)) for f in files)
    facts = [json.loads(f.with_suffix(".json").read_text()) for f in files]
    return {"render_s": round(sum(x["render_s"] for x in facts), 2),
            "encode_s": round(sum(x["encode_s"] for x in facts), 2),
            "videos": videos, "video_every": every, "wall_s": round(wall, 2),
            "eval_seconds": round(p.get("eval_seconds", wall), 2), "success_rate": p["success_rate"],
            "mean_steps": p["trajectory_steps"], "video_files": len(files), "frames": frames,
            "mb": round(sum(f.stat().st_size for f in files) / 1e6, 2)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("policy")
    ap.add_argument("--episodes", type=int, default=40)
    ap.add_argument("--videos", type=int, default=4)
    ap.add_argument("--every", default="1,2", help="video_every values to measure")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--extrapolate", type=int, default=200)
    ap.add_argument("--note", default="")
    ap.add_argument("--out", default="benchmarks/results/video_overhead.json")
    args = ap.parse_args()
    root = Path(tempfile.mkdtemp(prefix="dpkit-video-"))
    runs = []
    try:
        plan = [(0, 1)] + [(args.videos, int(e)) for e in args.every.split(",")] + [(0, 1)]
        for k, (videos, every) in enumerate(plan):
            r = run(args.policy, root / f"run{k}", args.episodes, args.seed, videos, every)
            runs.append(r)
            print(json.dumps(r), flush=True)
    finally:
        shutil.rmtree(root, ignore_errors=True)
    base = [r["wall_s"] for r in runs if not r["videos"]]
    base_s = sum(base) / len(base)
    scale = args.extrapolate / args.episodes
    for r in runs:
        if r["videos"]:
            extra = r["wall_s"] - base_s
            r["extra_s"] = round(extra, 2)
            r["overhead_pct_measured"] = round(100 * extra / base_s, 1)
            r[f"overhead_pct_at_{args.extrapolate}_episodes"] = round(100 * extra / (base_s * scale), 1)
            r["ms_per_frame"] = round(1000 * extra / max(r["frames"], 1), 1)
            cost = r["render_s"] + r["encode_s"]      # timed inside the worker: no load drift between runs
            r["video_cost_s"] = round(cost, 2)
            r[f"overhead_pct_at_{args.extrapolate}_episodes_from_cost"] = round(100 * cost / (base_s * scale), 1)
            r["render_ms_per_frame"] = round(1000 * r["render_s"] / max(r["frames"], 1), 1)
    res = {"issue": 32, "policy": args.policy, "episodes": args.episodes, "videos": args.videos,
           "command": f"python benchmarks/video_overhead.py {args.policy} --episodes {args.episodes} "
                      f"--videos {args.videos} --every {args.every}",
           "baseline_wall_s": base, "runs": runs, "cpus": os.cpu_count(), "load_average_after": os.getloadavg(),
           "note": args.note}
    Path(args.out).write_text(json.dumps(res, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
