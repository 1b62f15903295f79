"""Open-loop accuracy of policies: predicted chunks against the demonstrations'.

    python benchmarks/open_loop.py CKPT[@K[,K...]] [CKPT[@K...] ...] [--windows 256] [--seed 0]
        [--out benchmarks/results/open_loop.json]

For a fixed random set of training windows of each policy's own store, every
policy predicts the action chunk from the window's observations (seeded noise,
the same for every policy) and the script reports the mean squared error in the
normalised action space ([-1, 1]), over the whole chunk and over the executed
part (the first ``n_action_steps`` after the observation steps). It separates
"the network is inaccurate" from "the closed loop punishes a small error": a
student can match the data open-loop and still fail in the env, and vice versa.
Without ``@K`` a policy is sampled at its default step count.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

from dpkit.data.store import EpisodeStore
from dpkit.policy.checkpoint import resolve
from dpkit.policy.dataset import PolicyData
from dpkit.factory import load_policy


def parse(spec: str) -> tuple[str, list[int]]:
    path, _, ks = spec.partition("@")
    return path, [int(k) for k in ks.split(",") if k]


@torch.no_grad()
def open_loop(path: str, steps: list[int], windows: int, seed: int) -> list[dict]:
    policy = load_policy(path)
    store_path = (policy.meta.get("dataset") or {}).get("path")
    if not store_path or not Path(store_path).exists():
        raise SystemExit(f"error: {path}: its training store ({store_path}) is not here")
    data = PolicyData(EpisodeStore.open(store_path), policy.cfg, val_fraction=0.0, seed=0)
    rng = np.random.default_rng(seed)
    ids = rng.choice(len(data.train_windows), size=min(windows, len(data.train_windows)), replace=False)
    images, low, actions = data.batch(data.train_windows[np.sort(ids)], policy.normalizer)
    cond = policy.model.encode(images, low)
    to, na = policy.cfg.n_obs_steps, policy.cfg.n_action_steps
    rows = []
    for k in steps or [policy.default_steps]:
        gens = [torch.Generator().manual_seed(seed * 100_003 + i) for i in range(actions.shape[0])]
        pred = policy.sample(cond, k, gens)
        err = (pred - actions) ** 2
        rows.append({"policy": str(resolve(path)), "kind": policy.meta.get("kind", "diffusion"), "steps": k,
                     "windows": int(actions.shape[0]), "mse_chunk": float(err.mean()),
                     "mse_executed": float(err[:, to - 1:to - 1 + na].mean())})
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("policies", nargs="+", help="CKPT or CKPT@K[,K...]")
    ap.add_argument("--windows", type=int, default=256)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="benchmarks/results/open_loop.json")
    args = ap.parse_args(argv)
    rows = []
    for spec in args.policies:
        path, ks = parse(spec)
        for row in open_loop(path, ks, args.windows, args.seed):
            rows.append(row)
            print(f"{row['policy']:60s} K={row['steps']:3d}  MSE chunk {row['mse_chunk']:.5f}  "
                  f"executed {row['mse_executed']:.5f}", flush=True)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"command": "python benchmarks/open_loop.py " + " ".join(sys.argv[1:] if argv is None
                                                                                  else argv),
                               "windows": args.windows, "seed": args.seed, "rows": rows}, indent=1) + "\n")
    print(f"results in {out}")


if __name__ == "__main__":
    main()
