"""dpkit train --data DATA --preset tiny|chi2023 --obs state|rgb|seg[,...] --seed S|--seeds 0,1,2 --out DIR [--resume DIR]"""

from __future__ import annotations

from pathlib import Path

from dpkit.policy.train import train
from dpkit.policy.train_config import ALIASES, TrainConfig, train_config

Config = TrainConfig
build = train_config          # the preset (or the resumed run's config) below the given values
USAGE = "--data DATA.zarr --out DIR [--preset tiny|chi2023] [--obs state|rgb|seg[,wrist]] [--seed S] " \
        "[--seeds 0,1,2] [--train.steps N] [--resume DIR | --overwrite] [--device auto|cpu|cuda[:N]|mps]"


def run(cfg: TrainConfig) -> int:
    result = train(cfg)
    if not result.get("main_process", True):     # several processes (torchrun): the main one reports
        return 0
    if "runs" in result:                  # --seeds: one run per seed
        for r in result["runs"]:
            print(f"seed {r['seed']}: {r['steps']} steps in {r['train_seconds']:.0f} s, loss {r['train_loss']:.4f}, "
                  f"val loss {r['val_loss']:.4f}; policy in {Path(r['out']) / 'policy'}")
        print(f"trained {len(result['runs'])} seeds; loss {result['train_loss_mean']:.4f} "
              f"± {result['train_loss_std']:.4f}; evaluate them all with: dpkit eval {result['out']} ...")
        return 0
    print(f"trained {result['steps']} steps in {result['train_seconds']:.0f} s "
          f"({result['samples_per_second']:.0f} samples/s); loss {result['train_loss']:.4f}, "
          f"val loss {result['val_loss']:.4f}; policy in {Path(result['out']) / 'policy'}")
    return 0
