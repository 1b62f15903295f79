"""The training config: the loop's values, the policy's, and how a mapping (flags, a
recipe, a saved run) becomes one: aliases, presets and resume (docs/policy.md)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

from dpkit.config import DpkitError, check_seed, fold_aliases, from_dict, load_recipe, merge
from dpkit.data.store import read_attrs
from dpkit.policy.config import PolicyConfig, preset, with_store_inputs


MAX_STEPS = 10**9        # training steps: more is a typo (10^9 tiny steps take years)
MAX_BATCH = 2**16        # windows per batch


@dataclass
class LoopConfig:
    steps: int = 3000
    batch_size: int = 64
    lr: float = 1e-4
    weight_decay: float = 1e-6
    betas: tuple[float, float] = (0.95, 0.999)
    warmup_steps: int = 500
    ema_power: float = 0.75
    ema_max: float = 0.9999
    val_fraction: float = 0.05
    val_windows: int = 512
    val_every: int = 500
    ckpt_every: int = 500
    log_every: int = 10
    threads: int = 0                  # torch threads; 0: all cores
    obs_noise: float = 0.0            # std (m) of Gaussian noise on low-dim inputs in training
    # AdamW and the EMA update all tensors in batched calls (torch._foreach_*) instead of one
    # call per tensor. Measured on 2 CPU cores: x0.99-1.05 for tiny state, x1.00 for tiny
    # RGB (benchmarks/results/train_throughput.json), so off: the loop stays as it was.
    foreach: bool = False
    # The encoder and the U-Net through torch.compile, in place (the weights' names, so the
    # checkpoints and exact resume, stay as they are). Off by default: docs/policy.md, "Training
    # throughput" has what it gains and costs here.
    compile: bool = False

    def validate(self) -> None:
        """The values alone (pure: reads nothing, changes nothing); one line per mistake."""
        def finite(name: str) -> float:
            value = getattr(self, name)
            if not math.isfinite(value):
                raise DpkitError(f"train.{name} must be a finite number, got {value}")
            return value
        for name in ("steps", "batch_size", "val_every", "ckpt_every", "log_every"):
            if getattr(self, name) < 1:
                raise DpkitError(f"train.{name} must be positive, got {getattr(self, name)}")
        for name in ("warmup_steps", "val_windows", "threads"):
            if getattr(self, name) < 0:
                raise DpkitError(f"train.{name} must be 0 or more, got {getattr(self, name)}")
        for name, most in (("steps", MAX_STEPS), ("batch_size", MAX_BATCH)):
            if getattr(self, name) > most:
                raise DpkitError(f"train.{name} {getattr(self, name)} is more than a run takes ({most:,})")
        if finite("lr") <= 0:
            raise DpkitError(f"train.lr must be positive, got {self.lr}")
        for name in ("weight_decay", "obs_noise"):
            if finite(name) < 0:
                raise DpkitError(f"train.{name} must be 0 or more, got {getattr(self, name)}")
        if not all(math.isfinite(b) and 0.0 <= b < 1.0 for b in self.betas):
            raise DpkitError(f"train.betas must be two numbers in [0, 1), got {','.join(map(str, self.betas))}")
        if finite("ema_power") <= 0:
            raise DpkitError(f"train.ema_power must be positive, got {self.ema_power}")
        if not 0.0 <= finite("ema_max") <= 1.0:
            raise DpkitError(f"train.ema_max must be in [0, 1], got {self.ema_max}")
        if not 0.0 <= finite("val_fraction") < 1.0:
            raise DpkitError(f"train.val_fraction must be in [0, 1), got {self.val_fraction}")


@dataclass
class TrainConfig:
    """Train a diffusion policy on an episode store."""

    data: str = ""
    out: str = ""
    seed: int = 0
    seeds: tuple[int, ...] = ()       # several: one run per seed in OUT/seed-<s>/ (``seed`` is then unused)
    resume: str = ""
    overwrite: bool = False           # replace an earlier training in --out (only one dpkit wrote); else --resume
    progress: bool = True
    # auto: Accelerate's choice (a GPU where there is one, one per process under accelerate
    # launch / torchrun); cpu; cuda or cuda:N (one process); mps
    device: str = "auto"
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    train: LoopConfig = field(default_factory=LoopConfig)

    def validate(self) -> None:
        """Checks the values alone: reads no file and changes nothing (the store's
        declared inputs are filled in by :func:`train`)."""
        if not self.data:
            raise DpkitError("train needs --data DATA.zarr")
        if not self.out:
            raise DpkitError("train needs --out DIR")
        self.policy.validate()
        self.train.validate()
        check_seed(self.seed, "--seed")
        from dpkit.policy.base import resolve_device
        resolve_device(self.device)            # a bad name or a missing GPU fails here, in one line
        if len(set(self.seeds)) != len(self.seeds) or any(not 0 <= s < 2**63 for s in self.seeds):
            raise DpkitError(f"--seeds must be distinct non-negative integers, got {list(self.seeds)}")


# Short spellings of policy fields, on the command line, in recipes and in saved configs.
ALIASES = {"obs": "policy.obs", "preset": "policy.preset"}


def train_config(values: dict) -> TrainConfig:
    """The training config of a mapping as a user, a recipe or a saved run writes it, for
    every caller (CLI, experiments, quickstart): ``obs`` and ``preset`` stand for
    ``policy.obs`` and ``policy.preset``; the named preset's values (default ``tiny``,
    :func:`dpkit.policy.config.preset`) lie below the given ones. With ``resume: DIR``
    the run's saved config lies below them instead (so e.g. ``train.steps`` can be
    extended) and the run goes on in DIR."""
    values = fold_aliases(values, ALIASES)
    resume = values.get("resume")
    if resume:
        saved = Path(resume) / "train_config.yaml"
        if not saved.is_file():
            raise DpkitError(f"nothing to resume in {resume} (no train_config.yaml)")
        below = merge(fold_aliases(load_recipe(saved), ALIASES), {"out": str(resume)})
    else:
        below = preset((values.get("policy") or {}).get("preset") or "tiny")
    return from_dict(TrainConfig, merge(below, values))


def resolved(cfg: TrainConfig) -> TrainConfig:
    """``cfg`` with the policy inputs that its store declares filled in (a copy: the
    given config is not changed), checked."""
    cfg.validate()
    cfg = replace(cfg, policy=with_store_inputs(cfg.policy, read_attrs(cfg.data)))
    cfg.policy.validate()
    return cfg
