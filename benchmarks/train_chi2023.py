"""Training-step throughput of the chi2023 RGB policy (the size LeRobot's DiffusionPolicy is
compared at, docs/engines.md), variants side by side in one run, alternating.

    python benchmarks/train_chi2023.py [--variants eager,channels_last,compile] [--runs 3] [--rounds 2]
        [--threads 2] [--out benchmarks/results/train_chi2023.json]

A step is benchmarks/vs_lerobot.py's: batch 64, two 96x96 frames cropped to 84, the loss,
backward and AdamW, untrained weights. Variants:

* ``eager``: as dpkit trains today;
* ``channels_last``: the encoder's weights in channels-last memory format (oneDNN's preferred
  layout for convolutions on CPUs);
* ``compile``: the encoder and U-Net through ``torch.compile`` (its compile time reported apart).

samples/s per variant is the median over rounds (each round ``--runs`` timed steps after the
warm-up), and every variant's ratio to ``eager`` comes from the same rounds.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import torch
from latency import median_time          # benchmarks/latency.py (this script's folder is on sys.path)

from dpkit.config import from_dict
from dpkit.policy.config import PolicyConfig, preset
from dpkit.policy.diffusion import DiffusionModel
from dpkit.provenance import versions

VARIANTS = ("eager", "channels_last", "compile")


def build(variant: str):
    cfg = from_dict(PolicyConfig, {**preset("chi2023")["policy"], "obs": ["rgb"]})
    torch.manual_seed(0)
    model = DiffusionModel(cfg, lowdim_dim=2, action_dim=2).train()
    compile_s = 0.0
    if variant == "channels_last":
        model.encoder.to(memory_format=torch.channels_last)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
    g = torch.Generator().manual_seed(0)
    images = {"rgb": torch.rand(64, 2, 3, 96, 96, generator=g) * 2 - 1}
    low, act = torch.rand(64, 2, 2, generator=g) * 2 - 1, torch.rand(64, 16, 2, generator=g) * 2 - 1

    def step():
        loss = model.loss(images, low, act, generator=torch.Generator().manual_seed(1))
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    if variant == "compile":
        model.unet.compile()
        model.encoder.compile()
        t = time.perf_counter()
        step()                       # the compile itself
        compile_s = time.perf_counter() - t
    return step, sum(p.numel() for p in model.parameters()), compile_s


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", default="benchmarks/results/train_chi2023.json")
    a = ap.parse_args(argv)
    variants = a.variants.split(",")
    if variants[0] != "eager" or not set(variants) <= set(VARIANTS):
        raise SystemExit(f"--variants: eager first, then any of {', '.join(VARIANTS[1:])}")
    torch.set_num_threads(a.threads)
    built = {v: build(v) for v in variants}
    times: dict[str, list[float]] = {v: [] for v in variants}
    for r in range(a.rounds):
        for v in variants:
            times[v].append(median_time(built[v][0], a.runs, warmup=1))
            print(f"round {r}: {v:14s} {64 / times[v][-1]:.2f} samples/s", flush=True)
    med = {v: statistics.median(t) for v, t in times.items()}
    rows = {v: {"samples_per_s": 64 / med[v], "step_s_rounds": times[v], "ratio_to_eager": med["eager"] / med[v],
                "compile_seconds": built[v][2]} for v in variants}
    for v in variants:
        print(f"{v:14s} {rows[v]['samples_per_s']:.2f} samples/s  x{rows[v]['ratio_to_eager']:.2f} of eager", flush=True)
    doc = {"what": "chi2023 RGB training step (batch 64) throughput, variants in alternating rounds, one run",
           "command": "python " + " ".join([sys.argv[0], *(argv if argv is not None else sys.argv[1:])]),
           "threads": a.threads, "runs": a.runs, "rounds": a.rounds, "parameters": built["eager"][1],
           "variants": rows, "versions": versions()}
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(doc, indent=1) + "\n")
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
