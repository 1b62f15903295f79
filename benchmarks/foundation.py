"""Issue 2 acceptance figures: expert success, recording time, IK error, determinism.

    python benchmarks/foundation.py [--quick] [--out benchmarks/results/foundation.json]

Prints a table and writes the figures as JSON. ``--quick`` uses 20 episodes
instead of 200/199 (for a smoke run).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from dpkit.envs.config import PushCubeConfig
from dpkit.envs.push_cube import PushCubeEnv
from dpkit.stats import wilson_interval
from dpkit.record.recorder import RecordConfig, record


def digest(path: Path) -> str:
    h = hashlib.sha256()
    for f in sorted(p for p in path.rglob("*") if p.is_file() and p.name != "record_config.yaml"):
        h.update(str(f.relative_to(path)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def expert_success(expert: str, n: int, tmp: Path, variant_env: PushCubeConfig | None = None) -> dict:
    out = tmp / f"{expert}-success.zarr"
    cfg = RecordConfig(out=str(out), expert=expert, episodes=n, seed=0, workers=2, keep_failed=True,
                       env=variant_env or PushCubeConfig(), progress=False)
    s = record(cfg)
    lo, hi = wilson_interval(s["successes"], s["attempts"])
    return {"expert": expert, "attempts": s["attempts"], "successes": s["successes"],
            "success_rate": s["success_rate"], "ci95": [lo, hi], "strategies": s["strategies"]}


def recording_time(obs: tuple[str, ...], n: int, tmp: Path) -> dict:
    out = tmp / f"time-{'-'.join(obs)}.zarr"
    cfg = RecordConfig(out=str(out), expert="smooth", episodes=n, seed=0, workers=2, obs=obs, progress=False)
    t0 = time.perf_counter()
    s = record(cfg)
    seconds = time.perf_counter() - t0
    size = sum(f.stat().st_size for f in out.rglob("*") if f.is_file())
    return {"obs": list(obs), "episodes": s["kept"], "attempts": s["attempts"], "steps": s["steps_in_store"],
            "seconds": round(seconds, 1), "store_mb": round(size / 1e6, 1), "workers": 2}


def ik_tracking_error() -> dict:
    """Steady-state EE error 3 s after each of a grid of targets over the workspace.

    Position control moves the arm at the Panda's joint-velocity limits (a move
    across the whole table takes longer than 1.5 s), so each target of the
    serpentine visiting order is held for 3 s; the cube sits in a corner the
    path never sweeps.
    """
    env = PushCubeEnv(PushCubeConfig(action_mode="ee_abs"))
    errors = []
    env.reset(seed=0, options={"cube_xy": (0.40, 0.35)})
    targets = [(x, y) for i, x in enumerate((0.22, 0.30, 0.45, 0.60, 0.70))
               for y in ((-0.4, -0.2, 0.0, 0.2) if i % 2 == 0 else (0.2, 0.0, -0.2, -0.4))]
    for target in targets:
        for _ in range(60):
            env.step(env.ee_target_to_action(np.array(target)))
        ee = env.robot.ee_pos()
        errors.append(float(np.linalg.norm(ee - np.array([*target, env.cfg.ee_height]))) * 1000)
    env.close()
    return {"targets": len(targets), "mean_mm": float(np.mean(errors)), "max_mm": float(np.max(errors))}


def determinism(tmp: Path, n: int) -> dict:
    paths = []
    for workers in (1, 2):
        out = tmp / f"det-{workers}.zarr"
        record(RecordConfig(out=str(out), expert="smooth", episodes=n, seed=3, workers=workers, progress=False))
        paths.append(out)
    return {"episodes": n, "workers_compared": [1, 2], "identical": digest(paths[0]) == digest(paths[1])}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--out", default="benchmarks/results/foundation.json")
    args = ap.parse_args()
    n_succ, n_rec = (20, 20) if args.quick else (200, 199)
    tmp = Path(tempfile.mkdtemp(prefix="dpkit-foundation-"))
    try:
        results = {"machine": f"{os.cpu_count()} CPU cores", "experts": [], "recording": []}
        for expert in ("smooth", "grid"):
            results["experts"].append(expert_success(expert, n_succ, tmp))
        tc = PushCubeConfig(time_limit_s=5.0, action_mode="joints", latency="measured")
        results["experts"].append({**expert_success("fast", n_succ, tmp, tc), "variant": "time-critical"})
        results["recording"].append(recording_time(("state",), n_rec, tmp))
        results["recording"].append(recording_time(("state", "rgb", "seg"), n_rec, tmp))
        results["ik_tracking_error"] = ik_tracking_error()
        results["determinism"] = determinism(tmp, 10)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print("expert success (240 steps; time-critical: 5 s)")
    for e in results["experts"]:
        lo, hi = e["ci95"]
        print(f"  {e['expert']:<7} {e['successes']:>4}/{e['attempts']:<4} {100 * e['success_rate']:5.1f} % "
              f"[{100 * lo:.1f}, {100 * hi:.1f}]  strategies {e['strategies']}")
    for r in results["recording"]:
        print(f"  record {r['episodes']} smooth episodes, obs {','.join(r['obs'])}: {r['seconds']} s "
              f"({r['steps']} steps, {r['store_mb']} MB, {r['workers']} workers)")
    ik = results["ik_tracking_error"]
    print(f"  IK steady-state error over {ik['targets']} targets: mean {ik['mean_mm']:.3f} mm, max {ik['max_mm']:.3f} mm")
    print(f"  same seed, 1 vs 2 workers, bit-identical store: {results['determinism']['identical']}")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(results, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
