"""Chunk latency of each inference engine, timed in one run, alternating: eager PyTorch, the
exported ONNX graph (ONNX Runtime, CPU provider), ``torch.compile`` (``--engine compile``) and
eager under bf16 autocast (``--precision bf16``), at batch 1, for the tiny state policy and the
chi2023 RGB policy (untrained weights: the cost does not depend on their values).

    python benchmarks/engines.py --out benchmarks/results/engines_cpu.json [--threads 2] [--runs 30]
        [--engines eager,onnx,compile,bf16]

Per preset and K: the median ms of each engine's chunks (the same observation and noise each
run), eager over ONNX, and the parity of ONNX (and compile, bf16) against eager. Also the
one-forward limit: the eager U-Net alone once (what a 1-step chunk cannot go below in eager).
The compiled policy's first call (its compile time) is reported apart, not timed.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from latency import median_time          # benchmarks/latency.py (this script's folder is on sys.path)

from dpkit.config import from_dict
from dpkit.engines.onnx import example_obs, export_onnx, load_onnx_policy
from dpkit.policy.config import PolicyConfig, preset
from dpkit.policy.diffusion_policy import DiffusionPolicy, load_diffusion_policy
from dpkit.policy.normalizer import Normalizer

STATS = {"ee_pos": {"min": [-0.5, -0.5, 0.0], "max": [0.5, 0.5, 0.3]},
         "cube_pose": {"min": [-0.4, -0.4, -1.0, -1.0], "max": [0.4, 0.4, 1.0, 1.0]},
         "action": {"min": [-0.02, -0.02, -0.02], "max": [0.02, 0.02, 0.02]}}


def build(name: str, obs: list[str], folder: Path) -> Path:
    p = preset(name)["policy"]
    cfg = from_dict(PolicyConfig, {**p, "obs": obs, "diffusion": {"prediction_type": "sample"}})
    torch.manual_seed(0)
    policy = DiffusionPolicy.build(cfg, lowdim_dim=7, action_dim=3, normalizer=Normalizer(STATS),
                                   meta={"env_config": {"image_size": 96}})
    return policy.save(folder / f"{name}-{'-'.join(obs)}")


def _median_ms(fn, runs: int) -> float:
    return 1000 * median_time(fn, runs, warmup=1)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="benchmarks/results/engines_cpu.json")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--runs", type=int, default=30)
    ap.add_argument("--steps", default="1,10")
    ap.add_argument("--presets", default="tiny:state,chi2023:state+rgb")
    ap.add_argument("--engines", default="eager,onnx,compile,bf16")
    a = ap.parse_args(argv)
    engines = a.engines.split(",")
    if not {"eager", "onnx"} <= set(engines) or not set(engines) <= {"eager", "onnx", "compile", "bf16"}:
        raise SystemExit("--engines: eager and onnx, and any of compile, bf16")
    torch.set_num_threads(a.threads)
    steps = [int(k) for k in a.steps.split(",")]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for spec in a.presets.split(","):
            name, obs = spec.split(":")
            ckpt = build(name, obs.split("+"), tmp)
            eager = load_diffusion_policy(ckpt)
            obs1 = example_obs(eager, 1)
            gens = lambda: [torch.Generator().manual_seed(0)]       # noqa: E731
            images, low = eager.prepare(obs1)
            with torch.no_grad():
                cond = eager.model.encode(images, low)
                x = torch.randn(1, eager.horizon, eager.action_dim)
                t = torch.full((1,), 999, dtype=torch.long)
                one_forward = _median_ms(lambda: eager.model.unet(x, t, cond), a.runs)
                encoder = _median_ms(lambda: eager.model.encode(*eager.prepare(obs1)), a.runs)
            others = {}
            if "compile" in engines:
                others["compile"] = load_diffusion_policy(ckpt).set_engine("compile")
            if "bf16" in engines:
                others["bf16"] = load_diffusion_policy(ckpt).set_precision("bf16")
            for k in steps:
                facts = export_onnx(ckpt, k, tmp / f"{ckpt.name}-k{k}")
                onnx = load_onnx_policy(tmp / f"{ckpt.name}-k{k}", threads=a.threads)
                calls = {"eager": lambda: eager.predict_chunk(obs1, steps=k, generators=gens()),
                         "onnx": lambda: onnx.predict_chunk(obs1, generators=gens())}
                for e, pol in others.items():
                    calls[e] = (lambda pol=pol: pol.predict_chunk(obs1, steps=k, generators=gens()))
                first = {}
                if "compile" in calls:              # its compile time: the first call, not timed below
                    t = time.perf_counter()
                    calls["compile"]()
                    first["compile_first_call_s"] = time.perf_counter() - t
                ref = calls["eager"]()
                parity = {f"{e}_max_abs_diff": float(np.abs(calls[e]() - ref).max()) for e in others}
                ms = {e: [] for e in calls}
                for _ in range(3):                  # alternate, so drift hits all alike
                    for e, fn in calls.items():
                        ms[e].append(_median_ms(fn, a.runs))
                med = {e: statistics.median(v) for e, v in ms.items()}
                row = {"preset": name, "obs": obs, "parameters": eager.parameters, "steps": k,
                       **{f"{e}_ms": med[e] for e in calls}, **{f"{e}_runs_ms": ms[e] for e in calls},
                       "speedup": med["eager"] / med["onnx"],
                       **{f"eager_over_{e}": med["eager"] / med[e] for e in others},
                       "eager_unet_forward_ms": one_forward, "eager_encoder_ms": encoder,
                       "parity_max_abs_diff": facts["parity"]["max_abs_diff"], **parity, **first,
                       "export_seconds": facts["export_seconds"]}
                rows.append(row)
                print(f"{name:8s} {obs:10s} K={k:3d}  " + "  ".join(f"{e} {med[e]:8.2f} ms" for e in calls)
                      + f"  eager/onnx x{row['speedup']:.2f}  (U-Net forward {one_forward:.2f} ms, encoder "
                      f"{encoder:.2f} ms; parity {row['parity_max_abs_diff']:.1e})", flush=True)
    import onnxruntime
    doc = {"command": "python " + " ".join([sys.argv[0], *(argv if argv is not None else sys.argv[1:])]),
           "machine": f"{platform.machine()}, {torch.get_num_threads()} torch threads", "batch": 1,
           "threads": a.threads, "runs": a.runs, "engines": engines, "rows": rows,
           "versions": {"torch": torch.__version__, "onnxruntime": onnxruntime.__version__,
                        "numpy": np.__version__}}
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
