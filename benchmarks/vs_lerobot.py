"""dpkit's chi2023 policy against LeRobot 0.6.1's DiffusionPolicy at the same size, timed in one
run, alternating: chunk latency at batch 1 for K = 100, 10, 2, 1 with each of dpkit's engines
(eager PyTorch, the exported ONNX graph) and LeRobot's, and training samples/s at batch 64.

    python benchmarks/vs_lerobot.py --lerobot-python /work/lerobot-venv/bin/python \
        --out benchmarks/results/vs_lerobot.json [--rounds 3] [--runs 10] [--threads 2]

Both policies: one 96x96 RGB camera cropped to 84, a 2-dim state, 2-dim actions, obs 2 / horizon
16, ResNet-18 with GroupNorm, U-Net (256, 512, 1024), DDIM; untrained weights (the cost does not
depend on them). LeRobot runs in its own venv (``benchmarks/peer/lerobot_timing.py``) between
dpkit's rounds, so a drift of the machine's speed falls on both. Without ``--lerobot-python`` (or
where it does not run) the script says so and times dpkit alone. The ONNX engine is exported at
the K of ``--onnx-ks`` (1 and 10: a K = 100 graph unrolls 100 U-Nets).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import torch
from latency import median_time          # benchmarks/latency.py (this script's folder is on sys.path)

from dpkit.config import from_dict
from dpkit.engines.onnx import export_onnx, load_onnx_policy
from dpkit.policy.config import PolicyConfig, preset
from dpkit.policy.diffusion_policy import DiffusionPolicy, load_diffusion_policy
from dpkit.policy.normalizer import Normalizer

HERE = Path(__file__).resolve().parent


def _median_ms(fn, runs: int) -> float:
    return 1000 * median_time(fn, runs, warmup=1)


def _build(folder: Path) -> Path:
    cfg = from_dict(PolicyConfig, {**preset("chi2023")["policy"], "obs": ["rgb"],
                                   "diffusion": {"sampler": "ddim"}})
    norm = Normalizer({"ee_pos": {"min": [0.1, -0.5], "max": [0.8, 0.5]},
                       "action": {"min": [0.1, -0.5], "max": [0.8, 0.5]}})
    torch.manual_seed(0)
    return DiffusionPolicy.build(cfg, lowdim_dim=2, action_dim=2, normalizer=norm,
                                 meta={"env_config": {"image_size": 96}}).save(folder / "chi2023")


def _train_samples_per_s(policy: DiffusionPolicy, runs: int) -> float:
    model = policy.model.train()
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
    images = {"rgb": torch.rand(64, 2, 3, 96, 96) * 2 - 1}
    low, act = torch.rand(64, 2, 2) * 2 - 1, torch.rand(64, 16, 2) * 2 - 1

    def step():
        loss = model.loss(images, low, act)
        opt.zero_grad()
        loss.backward()
        opt.step()
    ms = _median_ms(step, runs)
    model.eval()
    return 64 / (ms / 1000)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--lerobot-python", default="", help="LeRobot 0.6.1's venv python (Python 3.12)")
    ap.add_argument("--out", default="benchmarks/results/vs_lerobot.json")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--ks", default="100,10,2,1")
    ap.add_argument("--onnx-ks", default="1,10")
    ap.add_argument("--train-runs", type=int, default=3)
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    ks, onnx_ks = [int(k) for k in a.ks.split(",")], [int(k) for k in a.onnx_ks.split(",")]
    rng = np.random.default_rng(0)
    obs = {"ee_pos": rng.uniform(0.2, 0.6, (1, 2, 2)).astype(np.float32),
           "rgb": rng.integers(0, 255, (1, 2, 96, 96, 3), dtype=np.uint8)}
    lerobot_ok = bool(a.lerobot_python) and Path(a.lerobot_python).exists()
    if not lerobot_ok:
        print("LeRobot not timed: give --lerobot-python PY (LeRobot 0.6.1's venv, Python 3.12; "
              "python3.12 -m venv V && V/bin/pip install 'lerobot[diffusion]==0.6.1')", file=sys.stderr)
    rounds: dict[str, list] = {"eager": [], "onnx": [], "lerobot": []}
    with tempfile.TemporaryDirectory() as tmp:
        ckpt = _build(Path(tmp))
        eager = load_diffusion_policy(ckpt)
        engines = {}
        for k in onnx_ks:
            export_onnx(ckpt, k, Path(tmp) / f"onnx-k{k}")
            engines[k] = load_onnx_policy(Path(tmp) / f"onnx-k{k}", threads=a.threads)
        gens = lambda: [torch.Generator().manual_seed(0)]               # noqa: E731
        for r in range(a.rounds):
            rounds["eager"].append({k: _median_ms(lambda: eager.predict_chunk(obs, steps=k, generators=gens()),
                                                  a.runs if k < 100 else max(2, a.runs // 4)) for k in ks})
            rounds["onnx"].append({k: _median_ms(lambda: engines[k].predict_chunk(obs, generators=gens()), a.runs)
                                   for k in onnx_ks})
            if lerobot_ok:
                res = subprocess.run([a.lerobot_python, str(HERE / "peer" / "lerobot_timing.py"), "--ks", a.ks,
                                      "--batches", "1", "--runs", str(a.runs), "--threads", str(a.threads),
                                      "--train-runs", str(a.train_runs if r == 0 else 1)],
                                     capture_output=True, text=True)
                if res.returncode != 0:
                    print(f"LeRobot timing failed: {res.stderr.strip().splitlines()[-1:]}", file=sys.stderr)
                    lerobot_ok = False
                else:
                    rounds["lerobot"].append(json.loads(res.stdout.strip().splitlines()[-1]))
            print(f"round {r + 1}/{a.rounds}: eager {rounds['eager'][-1]}, onnx {rounds['onnx'][-1]}"
                  + (f", lerobot {rounds['lerobot'][-1]['batches']['1']['k']}" if rounds["lerobot"] else ""),
                  flush=True)
        dpkit_train = _train_samples_per_s(eager, a.train_runs)

    def med(vals):
        return statistics.median(vals)
    doc = {"dpkit": {"eager": {f"k{k}_ms": med([r[k] for r in rounds["eager"]]) for k in ks},
                     "onnx": {f"k{k}_ms": med([r[k] for r in rounds["onnx"]]) for k in onnx_ks},
                     "train_samples_per_s": dpkit_train, "parameters": eager.parameters}}
    if rounds["lerobot"]:
        lr = rounds["lerobot"]
        doc["lerobot"] = {**{f"k{k}_ms": med([x["batches"]["1"]["k"][str(k)] for x in lr]) for k in ks},
                          "encoder_ms": med([x["batches"]["1"]["encoder_ms"] for x in lr]),
                          "unet_forward_ms": med([x["batches"]["1"]["unet_forward_ms"] for x in lr]),
                          "train_samples_per_s": lr[0]["train_samples_per_s"], "parameters": lr[0]["parameters"],
                          "torch": lr[0]["torch"]}
        fast = min(doc["dpkit"]["onnx"].get("k1_ms", 1e9), doc["dpkit"]["eager"]["k1_ms"])
        doc["ratios"] = {"fastest_k1_over_lerobot_k1": fast / doc["lerobot"]["k1_ms"],
                         "lerobot_k10_over_fastest_k1": doc["lerobot"].get("k10_ms", float("nan")) / fast,
                         "lerobot_k100_over_fastest_k1": doc["lerobot"].get("k100_ms", float("nan")) / fast,
                         "train_dpkit_over_lerobot": dpkit_train / doc["lerobot"]["train_samples_per_s"]}
    doc.update({"command": "python " + " ".join([sys.argv[0], *(argv if argv is not None else sys.argv[1:])]),
                "threads": a.threads, "rounds": a.rounds, "runs": a.runs, "batch": 1,
                "rounds_ms": {k: [{str(kk): vv for kk, vv in r.items()} if k != "lerobot" else r["batches"]["1"]
                                  for r in v] for k, v in rounds.items()},
                "versions": {"torch": torch.__version__}})
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(doc, indent=1) + "\n")
    print(json.dumps({k: doc[k] for k in ("dpkit", "lerobot", "ratios") if k in doc}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
