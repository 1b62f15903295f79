"""Training throughput (samples/s) of the tiny state and tiny RGB presets, variants side by side.

    python benchmarks/train_throughput.py --data STORE.zarr [--obs state,rgb] [--steps 40] [--rounds 3]
        [--variants before,foreach,threads1,bf16,compile] [--out benchmarks/results/train_throughput.json]

Every variant is a real :class:`dpkit.policy.train.Trainer` on the same store and seed; a
step is what the training loop does (batch from the store, loss, backward, AdamW, LR
schedule, EMA), without the loop's logging. The variants run in alternating rounds of
``--steps`` steps after one warm-up round, so a change of the machine's speed falls on
all of them; samples/s is the median over rounds, and every variant is also given as a
ratio to ``before`` measured in the same rounds.

* ``before``: the loop as it is by default (AdamW and EMA one call per tensor), 2 threads.
* ``foreach``: AdamW and EMA over all tensors in batched calls (``--train.foreach true``).
* ``threads1``: ``foreach`` at 1 torch thread.
* ``bf16``: ``foreach`` with the loss under ``torch.autocast("cpu", bfloat16)``.
* ``compile``: ``foreach`` with the U-Net and encoder through ``torch.compile`` (compile
  time not counted: it is reported apart).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import statistics
import sys
import time
from pathlib import Path

import torch

from dpkit import seeding
from dpkit.policy.train import Trainer, _batch_windows
from dpkit.policy.train_config import resolved, train_config
from dpkit.provenance import versions

VARIANTS = ("before", "foreach", "threads1", "bf16", "compile")


def make(data: str, obs: str, variant: str, batch: int):
    values = {"data": data, "out": f"/tmp/dpkit-throughput-{obs}-{variant}", "obs": [obs], "progress": False,
              "train": {"steps": 10 ** 6, "val_every": 10 ** 9, "ckpt_every": 10 ** 9, "batch_size": batch,
                        "foreach": variant != "before"}}
    tr = Trainer(resolved(train_config(values)))
    compile_s = 0.0
    if variant == "compile":
        t = time.perf_counter()
        tr.model.unet = torch.compile(tr.model.unet)
        tr.model.encoder = torch.compile(tr.model.encoder)
        compile_s = time.perf_counter() - t
    return tr, compile_s


def steps(tr: Trainer, start: int, n: int, variant: str) -> float:
    """Run n training steps from ``start``; their wall seconds."""
    torch.set_num_threads(1 if variant == "threads1" else 2)
    cfg, loop = tr.cfg, tr.cfg.train
    nw = len(tr.data.train_windows)
    amp = torch.autocast("cpu", dtype=torch.bfloat16) if variant == "bf16" else contextlib.nullcontext()
    t0 = time.perf_counter()
    for step in range(start, start + n):
        ids = _batch_windows(nw, loop.batch_size, cfg.seed, step)
        images, low, act = tr.data.batch(tr.data.train_windows[ids])
        g = seeding.generator(cfg.seed, step, 0)
        with amp:
            loss = tr._loss(images, low, act, g)
        tr.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        tr.optimizer.step()
        tr.lr_schedule.step()
        tr.ema.step(tr.model.parameters())
        float(loss.detach())
    return time.perf_counter() - t0


def bench(data: str, obs: str, variants: list[str], n: int, rounds: int, batch: int) -> dict:
    trainers = {}
    out = {"obs": obs, "batch": batch, "steps_per_round": n, "rounds": rounds, "variants": {}}
    for v in variants:
        trainers[v], compile_s = make(data, obs, v, batch)
        out["variants"][v] = {"compile_s": compile_s, "round_s": []}
    step = 0
    for r in range(rounds + 1):                 # round 0 warms up (and compiles)
        for v in variants:
            t = steps(trainers[v], step, n, v)
            if r == 0:
                out["variants"][v]["warmup_s"] = t
            else:
                out["variants"][v]["round_s"].append(t)
        step += n
    base = out["variants"].get("before")
    for v, row in out["variants"].items():
        row["samples_per_s"] = n * batch / statistics.median(row["round_s"])
        if base:
            row["ratio_to_before"] = statistics.median(b / a for a, b in zip(row["round_s"], base["round_s"]))
        print(f"{obs:6} {v:9} {row['samples_per_s']:8.0f} samples/s"
              + (f"  x{row['ratio_to_before']:.2f} of before" if base else ""), flush=True)
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", required=True, help="a push-cube store recorded with --obs state,rgb")
    ap.add_argument("--obs", default="state,rgb")
    ap.add_argument("--variants", default="before,foreach,threads1")
    ap.add_argument("--steps", type=int, default=40)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--out", default="benchmarks/results/train_throughput.json")
    args = ap.parse_args(argv)
    variants = args.variants.split(",")
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown:
        raise SystemExit(f"error: unknown variant {unknown[0]} (known: {', '.join(VARIANTS)})")
    given = sys.argv[1:] if argv is None else argv
    res = {"command": "python benchmarks/train_throughput.py " + " ".join(given), "versions": versions(),
           "results": [bench(args.data, o, variants, args.steps, args.rounds, args.batch)
                       for o in args.obs.split(",")]}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(res, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
