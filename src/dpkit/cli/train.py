"""dpkit train --data DATA --preset tiny|chi2023 --obs state|rgb|seg[,...] --seed S|--seeds 0,1,2 --out DIR [--resume DIR]"""

from __future__ import annotations

from pathlib import Path

from dpkit.config import DpkitError, load_recipe, merge
from dpkit.policy.config import preset, train_preset
from dpkit.policy.train import TrainConfig, train

Config = TrainConfig
USAGE = "--data DATA.zarr --out DIR [--preset tiny|chi2023] [--obs state|rgb|seg[,wrist]] [--seed S] " \
        "[--seeds 0,1,2] [--train.steps N] [--resume DIR]"


def _flag(argv: list[str], name: str) -> str | None:
    for i, tok in enumerate(argv):
        if tok == f"--{name}" and i + 1 < len(argv):
            return argv[i + 1]
        if tok.startswith(f"--{name}="):
            return tok.split("=", 1)[1]
    return None


def base(argv: list[str]) -> dict:
    """The preset's sizes; with --resume, the run's saved config (the CLI may extend steps)."""
    resume = _flag(argv, "resume")
    if resume:
        saved = Path(resume) / "train_config.yaml"
        if not saved.is_file():
            raise DpkitError(f"nothing to resume in {resume} (no train_config.yaml)")
        return merge(load_recipe(saved), {"resume": resume})
    name = _flag(argv, "preset") or "tiny"
    return {"policy": preset(name), "train": train_preset(name)}


def run(cfg: TrainConfig) -> int:
    result = train(cfg)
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
