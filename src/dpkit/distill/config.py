"""Configuration of distillation (docs/distillation.md)."""

from __future__ import annotations

from dataclasses import dataclass, field

from dpkit.config import DpkitError

METHODS = ("progressive", "temperature", "staged", "consistency")
LOSSES = ("V1", "V2", "V3", "V4")


@dataclass
class StageConfig:
    """One stage of the staged ("3a-3") schedule (seed Table 5.3)."""

    num_train_timesteps: int = 100     # training timesteps drawn from this many grid points
    temperature: float = 1.0
    epochs: float = 1.0
    steps: int = 0                     # iterations; overrides epochs when > 0
    lr: float = 1e-4


@dataclass
class DistillConfig:
    """Distil a trained diffusion policy into a few-step student."""

    teacher: str = ""
    out: str = ""
    overwrite: bool = False            # replace an earlier distillation in --out (only one dpkit wrote)
    method: str = "progressive"
    data: str = ""                     # default: the teacher's training store
    seed: int = 0
    batch_size: int = 64
    lr: float = 1e-4
    weight_decay: float = 1e-6
    progress: bool = True
    threads: int = 0
    # The student's weights at the end of a stage: a moving average (warm-up as in the
    # teacher's training, decay capped here; 0: the raw weights); learning-rate schedule
    # within a stage: constant | cosine (to 0).
    ema: float = 0.9999
    lr_schedule: str = "constant"
    # Iterations: ``steps_per_stage`` when > 0, else ``epochs_per_stage`` epochs of the data.
    epochs_per_stage: float = 15.0
    steps_per_stage: int = 0
    epochs_scale: float = 1.0          # multiplies every epoch count (the seed's epochs at small size)
    # progressive (Salimans & Ho 2022)
    start_steps: int = 16              # the teacher's sampler steps the chain starts from
    final_steps: int = 1               # halve down to this (2 or 1)
    # v_prediction + V2 by measurement (docs/distillation.md: the eps-teacher's weights read
    # as v are already right at low noise; 1-step success 60.2 % vs 39.6 % for sample + V1);
    # experiments/distill-progressive.yaml keeps the seed's sample + V1.
    student_prediction: str = "v_prediction"  # sample | v_prediction
    final_tanh: bool = False
    first_stage_factor: float = 2.0    # the first stage also re-parametrises the output: longer
    loss: str = "V2"
    hard_weight: float = 0.5           # V3/V4: weight of the data ("hard") term
    soft_weight: float = 0.5           # V3/V4: weight of the teacher ("soft") term
    temperature: float = 1.0           # V3/V4 temperature of the soft term
    # temperature ("3a-2"): T_s = t_init / (s + 1), S stages, eps space
    t_init: float = 2.0
    stages: int = 3
    scale_temperature: bool = True     # False: "Dest1", temperature held at t_init
    eval_steps: int = 2                # default steps of temperature/staged students
    # staged ("3a-3"): explicit stages
    schedule: list[StageConfig] = field(default_factory=list)
    # consistency (Song et al. 2023; Prasad et al. 2024)
    cd_grid: int = 20                  # discretisation points of the consistency ODE
    cd_ema: float = 0.95               # target network EMA
    cd_steps: int = 1                  # default sampling steps of the student
    sigma_data: float = 0.5

    def validate(self) -> None:
        if not self.teacher:
            raise DpkitError("distill needs a teacher checkpoint")
        if not self.out:
            raise DpkitError("distill needs --out DIR")
        if self.method not in METHODS:
            raise DpkitError(f"unknown method '{self.method}' (known: {', '.join(METHODS)})")
        if self.loss not in LOSSES:
            raise DpkitError(f"unknown loss weighting '{self.loss}' (known: {', '.join(LOSSES)})")
        if self.lr_schedule not in ("constant", "cosine"):
            raise DpkitError(f"unknown lr_schedule '{self.lr_schedule}' (constant | cosine)")
        if not 0.0 <= self.ema < 1.0:
            raise DpkitError("ema must be in [0, 1)")
        if self.student_prediction not in ("sample", "v_prediction"):
            raise DpkitError("student_prediction must be sample or v_prediction")
        ratio = self.start_steps // max(1, self.final_steps)
        if self.final_steps < 1 or self.start_steps % self.final_steps or ratio & (ratio - 1):
            raise DpkitError("progressive needs start_steps = final_steps * 2^k (e.g. 16 and 1)")
        if self.method == "staged" and not self.schedule:
            raise DpkitError("method 'staged' needs a schedule (see experiments/distill-staged-*.yaml)")
        if self.temperature <= 0 or self.t_init <= 0:
            raise DpkitError("temperatures must be positive")
