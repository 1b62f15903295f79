"""The worked example of docs/generic-envs.md, run end to end on dpkit's defaults.

Records the toy Gymnasium task of the tests (``tests/generic_env.py``) with its scripted expert
and with the ``zero`` and ``random`` baselines, trains the tiny preset on the expert's store with
no other flag than the step count, and evaluates it in the Dict env and, through the observation
mapping, in the Box env on the same 100 seeded episodes (not the training episodes); then the same
store on a short budget (the test's narrow U-Net, 150 steps) with x0 and with epsilon prediction.
Writes every
figure (successes, Wilson intervals, training time and losses) to one results file::

    python benchmarks/generic_toy.py --out runs/generic-toy --publish benchmarks/results/generic_toy.json

About 5 min on 2 CPU cores (the training, 2000 steps at 1 thread, is most of it).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ENV = ["--env-id", "DpkitTest/PointReach-v0", "--env-module", "generic_env"]
BOX = ["--env-id", "DpkitTest/PointReachBox-v0", "--env-module", "generic_env",
       "--gym.obs.pos", "[0:2]", "--gym.obs.goal", "[2:4]"]


def _dpkit(*args: str) -> None:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "tests"), os.environ.get("PYTHONPATH", "")])}
    subprocess.run([sys.executable, "-m", "dpkit", *args], check=True, env=env)


def _recording(store: Path) -> dict:
    """The last recording session of a store (attempts, successes) with its Wilson interval."""
    from dpkit.data.store import EpisodeStore
    from dpkit.stats import wilson_interval
    s = EpisodeStore.open(store).attrs["recordings"][-1]
    return {"successes": s["successes"], "episodes": s["attempts"], "success_rate": s["successes"] / s["attempts"],
            "ci95": list(wilson_interval(s["successes"], s["attempts"]))}


def _policy(eval_dir: Path) -> dict:
    p = json.loads((eval_dir / "summary.json").read_text())["policies"][0]
    return {k: p[k] for k in ("successes", "episodes", "success_rate", "ci95", "trajectory_steps_success")}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="runs/generic-toy", help="run folder")
    ap.add_argument("--publish", default="", help="also write the results file here")
    ap.add_argument("--steps", type=int, default=2000, help="training steps")
    ap.add_argument("--short-steps", type=int, default=150, help="training steps of the prediction-type probe")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rows, t0 = {}, time.perf_counter()
    for name, expert, seed in (("expert", "generic_env:expert", 0), ("zero", "zero", 1), ("random", "random", 1)):
        store = out / f"{name}.zarr"
        if not store.exists():
            _dpkit("record-gym", *ENV, "--expert", expert, "--episodes", "100", "--seed", str(seed),
                   "--out", str(store))
        rows[name] = _recording(store)
    if not (out / "run" / "policy").exists():
        t = time.perf_counter()
        _dpkit("train", "--data", str(out / "expert.zarr"), "--out", str(out / "run"), "--preset", "tiny",
               "--train.steps", str(a.steps), "--train.threads", "1")
        (out / "train_seconds.txt").write_text(f"{time.perf_counter() - t:.1f}\n")
    for name, extra in (("dict", ENV), ("box", BOX)):
        if not (out / f"eval-{name}" / "summary.json").exists():
            _dpkit("eval", str(out / "run" / "policy"), "--out", str(out / f"eval-{name}"), "--episodes", "100",
                   "--seed", "1", "--workers", "1", *extra)
        rows[f"policy-{name}"] = _policy(out / f"eval-{name}")
    # The prediction type on a short budget (the test's narrow U-Net and 150 steps): why x0 is the
    # default for generic stores too (docs/policy.md, "Defaults").
    for pred in ("sample", "epsilon"):
        run = out / f"short-{pred}"
        if not (run / "policy").exists():
            _dpkit("train", "--data", str(out / "expert.zarr"), "--out", str(run), "--preset", "tiny",
                   "--policy.unet.down_dims", "16,32", "--policy.unet.step_embed_dim", "16",
                   "--policy.diffusion.prediction_type", pred, "--train.batch_size", "32", "--train.lr", "3e-3",
                   "--train.warmup_steps", "5", "--train.steps", str(a.short_steps), "--train.threads", "1")
        if not (out / f"eval-short-{pred}" / "summary.json").exists():
            _dpkit("eval", str(run / "policy"), "--out", str(out / f"eval-short-{pred}"), "--episodes", "100",
                   "--seed", "1", "--workers", "1", *ENV)
        rows[f"short-{pred}"] = _policy(out / f"eval-short-{pred}")
    losses = [json.loads(line) for line in (out / "run" / "losses.jsonl").read_text().splitlines() if line.strip()]
    from dpkit.data.store import EpisodeStore
    store = EpisodeStore.open(out / "expert.zarr")
    doc = {"what": "docs/generic-envs.md worked example: the toy PointReach task, dpkit defaults, tiny preset",
           "command": "python benchmarks/generic_toy.py --out runs/generic-toy --publish benchmarks/results/generic_toy.json",
           "train_steps": a.steps, "short_steps": a.short_steps, "store_episodes": store.n_episodes, "store_steps": store.n_steps,
           "train_seconds": float((out / "train_seconds.txt").read_text()) if (out / "train_seconds.txt").exists()
           else None,
           "loss_last_100_steps": sum(r["loss"] for r in losses[-100:]) / len(losses[-100:]),
           "rows": rows, "seconds": time.perf_counter() - t0}
    text = json.dumps(doc, indent=1) + "\n"
    (out / "generic_toy.json").write_text(text)
    if a.publish:
        Path(a.publish).write_text(text)
    for k, r in rows.items():
        print(f"{k:14s} {r['successes']:3d}/{r['episodes']} ({100 * r['success_rate']:.1f} %, "
              f"CI {100 * r['ci95'][0]:.1f}-{100 * r['ci95'][1]:.1f} %)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
