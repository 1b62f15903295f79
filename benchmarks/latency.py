"""predict_chunk latency and training throughput of the tiny and chi2023 presets.

    python benchmarks/latency.py [--presets tiny,chi2023] [--runs 20] [--threads T] [--interleave]
                                 [--sampler ddim|ddim_grid|ddpm|dpmsolver|consistency]
                                 [--out benchmarks/results/latency.json]

For every preset (RGB observations, 96x96 images cropped to 84) and batch size (1,
32), one run times: the observation encoder pass, one U-Net forward, and
``predict_chunk`` at K = 100, 10, 2, 1 (DDIM, or ``--sampler``). Medians of ``--runs`` repetitions;
with ``--interleave`` the three are timed in alternating rounds for each K, so that a
change of the machine's speed during the run (other jobs, clocks) does not fall on
the chunk alone.
The goal: chunk <= 1.2 x (encoder + K x U-Net forward), i.e. sampling adds at most
20 % of overhead (scheduler, normalisation, tensor conversion) to the network
work. Training throughput is samples/s of forward + backward + AdamW at batch 64.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

import numpy as np
import torch

from dpkit.config import from_dict
from dpkit.policy.config import PolicyConfig, preset
from dpkit.policy.diffusion import DiffusionModel
from dpkit.policy.base import check_engine, check_precision, resolve_device
from dpkit.policy.diffusion_policy import DiffusionPolicy
from dpkit.policy.normalizer import Normalizer
from dpkit.policy.samplers import sampler_names


DEVICE = torch.device("cpu")
PRECISION, ENGINE = "fp32", "eager"


def sync() -> None:
    """Wait for the GPU's queued work (a timed call ends when its kernels have run)."""
    if DEVICE.type == "cuda":
        torch.cuda.synchronize(DEVICE)


def median_time(fn, runs: int, warmup: int = 2) -> float:
    for _ in range(warmup):
        fn()
    sync()
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        fn()
        sync()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def median_times(fns: dict, runs: int, warmup: int = 1) -> dict[str, float]:
    """Median seconds of several callables timed in interleaved rounds (each once per
    round), so that a drift of the machine's speed hits all of them alike."""
    for _ in range(warmup):
        for fn in fns.values():
            fn()
    times: dict[str, list[float]] = {name: [] for name in fns}
    sync()
    for _ in range(runs):
        for name, fn in fns.items():
            t = time.perf_counter()
            fn()
            sync()
            times[name].append(time.perf_counter() - t)
    return {name: statistics.median(v) for name, v in times.items()}


def build(name: str, sampler: str = "ddim") -> DiffusionPolicy:
    cfg = from_dict(PolicyConfig, {**preset(name)["policy"], "obs": ["rgb"], "diffusion": {"sampler": sampler}})
    norm = Normalizer({"ee_pos": {"min": [0.1, -0.5], "max": [0.8, 0.5]},
                       "action": {"min": [0.1, -0.5], "max": [0.8, 0.5]}})
    torch.manual_seed(0)
    return DiffusionPolicy(cfg, DiffusionModel(cfg, lowdim_dim=2, action_dim=2), norm).to(DEVICE)


def bench_preset(name: str, runs: int, batches: list[int], ks: list[int], interleave: bool = False,
                 sampler: str = "ddim") -> dict:
    pol = build(name, sampler).set_precision(PRECISION).set_engine(ENGINE)
    model = pol.model
    out = {"preset": name, "sampler": sampler, "parameters": pol.parameters,
           "encoder_parameters": sum(p.numel() for p in model.encoder.parameters()),
           "unet_parameters": sum(p.numel() for p in model.unet.parameters()), "batches": {}}
    rng = np.random.default_rng(0)
    for b in batches:
        def runs_for(k: int, b: int = b) -> int:      # a K = 100 chunk of chi2023 at batch 32 takes ~15 s
            return runs if (k < 100 or name == "tiny" or b == 1) else max(5, runs // 4)

        obs = {"ee_pos": rng.uniform(0.2, 0.6, (b, 2, 2)).astype(np.float32),
               "rgb": rng.integers(0, 255, (b, 2, 96, 96, 3), dtype=np.uint8)}
        with torch.no_grad():
            images, low = pol.prepare(obs)
            cond = model.encode(images, low)
            x = torch.randn(b, pol.horizon, pol.action_dim, device=DEVICE)
            t = torch.full((b,), 50, device=DEVICE)
            # (at bf16/fp16 the encoder and U-Net forwards run under autocast themselves: set_precision)
            timers = {"encoder": lambda: model.encode(*pol.prepare(obs)), "unet": lambda: model.unet(x, t, cond)}
            if interleave:
                rows = {}
                for k in ks:
                    rows[k] = median_times({**timers, "chunk": lambda: pol.predict_chunk(obs, steps=k)}, runs_for(k))
                enc = statistics.median(rows[k]["encoder"] for k in ks)
                unet = statistics.median(rows[k]["unet"] for k in ks)
            else:
                enc = median_time(timers["encoder"], runs)
                unet = median_time(timers["unet"], runs)
        row = {"encoder_ms": 1000 * enc, "unet_forward_ms": 1000 * unet, "k": {}}
        for k in ks:
            if interleave:      # the bound from the encoder and U-Net times of the same rounds
                chunk, bound = rows[k]["chunk"], rows[k]["encoder"] + k * rows[k]["unet"]
            else:
                chunk = median_time(lambda: pol.predict_chunk(obs, steps=k), runs_for(k), warmup=1)
                bound = enc + k * unet
            row["k"][str(k)] = {"chunk_ms": 1000 * chunk, "encoder_plus_k_unet_ms": 1000 * bound,
                                "ratio": chunk / bound, "runs": runs_for(k)}
            print(f"{name:8} batch {b:2d} K={k:3d}: chunk {1000 * chunk:9.2f} ms, encoder+K*unet "
                  f"{1000 * bound:9.2f} ms, ratio {chunk / bound:.3f}", flush=True)
        out["batches"][str(b)] = row
    # Training throughput at batch 64.
    model.train()
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
    bsz = 64
    images = {"rgb": torch.rand(bsz, 2, 3, 96, 96, device=DEVICE) * 2 - 1}
    low = torch.rand(bsz, 2, 2, device=DEVICE) * 2 - 1
    act = torch.rand(bsz, 16, 2, device=DEVICE) * 2 - 1

    def step():
        loss = model.loss(images, low, act)
        opt.zero_grad()
        loss.backward()
        opt.step()

    tstep = median_time(step, max(3, runs // 4), warmup=1)
    out["train_samples_per_s"] = bsz / tstep
    out["train_step_ms"] = 1000 * tstep
    print(f"{name:8} training: {bsz / tstep:.0f} samples/s ({1000 * tstep:.0f} ms per batch of {bsz})", flush=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--presets", default="tiny,chi2023")
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--batches", default="1,32")
    ap.add_argument("--ks", default="100,10,2,1")
    ap.add_argument("--out", default="benchmarks/results/latency.json")
    ap.add_argument("--sampler", default="ddim", choices=sampler_names(),
                    help="the sampler of every chunk (dpkit.policy.samplers)")
    ap.add_argument("--interleave", action="store_true",
                    help="time encoder, U-Net forward and chunk in alternating rounds for every K (the ratio's "
                         "bound then comes from the same rounds as the chunk) instead of one after the other")
    ap.add_argument("--threads", type=int, default=0,
                    help="torch threads (0: all cores). On a loaded machine use 1: with more threads than free "
                         "cores, the many small ops of a sampling loop wait on each other")
    ap.add_argument("--device", default="cpu", help="auto | cpu | cuda[:N] | mps (where the networks run)")
    ap.add_argument("--precision", default="fp32", help="fp32 | bf16 | fp16 (torch.autocast on the device)")
    ap.add_argument("--engine", default="eager", help="eager | compile (torch.compile; its first calls compile)")
    args = ap.parse_args()
    global DEVICE, PRECISION, ENGINE
    DEVICE = resolve_device(args.device)
    PRECISION, ENGINE = check_precision(args.precision), check_engine(args.engine)
    torch.set_num_threads(args.threads or os.cpu_count() or 1)
    res = {"device": str(DEVICE) + (f" ({torch.cuda.get_device_name(DEVICE)})" if DEVICE.type == "cuda" else ""), "threads": torch.get_num_threads(), "torch": torch.__version__,
           "interleave": args.interleave, "precision": PRECISION, "engine": ENGINE, "presets": []}
    for name in args.presets.split(","):
        res["presets"].append(bench_preset(name, args.runs, [int(b) for b in args.batches.split(",")],
                                           [int(k) for k in args.ks.split(",")], args.interleave,
                                           args.sampler))
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(res, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
