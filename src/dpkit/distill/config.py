"""Configuration of distillation (docs/distillation.md)."""

from __future__ import annotations

from dataclasses import dataclass, field

from dpkit.config import DpkitError, check_seed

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
    # auto: the first CUDA GPU, else MPS, else the CPU (dpkit.policy.base.resolve_device). The
    # noise and the timesteps are drawn on the CPU, so a seed gives the same draws on every device.
    device: str = "auto"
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
    # Explicit sampler steps of the chain, the teacher's first (the seed's Alg. 1 halves 100 with
    # floor: [100, 50, 25, 12, 6, 3, 1]); replaces start_steps/final_steps. A stage that does not
    # halve exactly targets the teacher's DDIM path through its grid points between the student's
    # t and t' (progressive.stage_paths). Empty: halve start_steps down to final_steps.
    chain: list[int] = field(default_factory=list)
    # v_prediction + V2 by measurement (docs/distillation.md: the eps-teacher's weights read
    # as v are already right at low noise; 1-step success 60.2 % vs 39.6 % for sample + V1);
    # experiments/distill-progressive.yaml keeps the seed's sample + V1.
    # auto: v_prediction for an epsilon teacher (above), sample for a sample teacher (its
    # weights already predict x0, so the student starts where the teacher is), else the teacher's
    student_prediction: str = "auto"  # auto | sample | v_prediction
    final_tanh: bool = False
    first_stage_factor: float = 2.0    # the first stage also re-parametrises the output: longer
    loss: str = "V2"
    hard_weight: float = 0.5           # V3/V4: weight of the data ("hard") term
    soft_weight: float = 0.5           # V3/V4: weight of the teacher ("soft") term
    temperature: float = 1.0           # V3/V4 temperature of the soft term
    # temperature ("3a-2"): T_s = t_init / (s + 1), S stages, eps space
    t_init: float = 2.0
    stages: int = 3
    # s of the first stage: 0 gives T = 2, 1, 0.67 (T_init first, as the seed's prose and
    # Table 5.3); 1 the seed's Algorithm 2 as written (s = 1..S: T = 1, 0.67, 0.5)
    temperature_from: int = 0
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
        check_seed(self.seed, "--seed")
        from dpkit.policy.base import resolve_device
        resolve_device(self.device)            # a bad name or a missing GPU fails here, in one line
        for name in ("batch_size", "stages", "eval_steps", "cd_grid", "cd_steps", "start_steps"):
            if getattr(self, name) < 1:
                raise DpkitError(f"{name} must be positive, got {getattr(self, name)}")
        for name in ("threads", "steps_per_stage"):
            if getattr(self, name) < 0:
                raise DpkitError(f"{name} must be 0 or more, got {getattr(self, name)}")
        for name in ("lr", "epochs_scale", "first_stage_factor", "sigma_data"):
            if not 0 < getattr(self, name) < float("inf"):
                raise DpkitError(f"{name} must be a positive number, got {getattr(self, name)}")
        for name in ("weight_decay", "epochs_per_stage", "hard_weight", "soft_weight"):
            if not 0 <= getattr(self, name) < float("inf"):
                raise DpkitError(f"{name} must be 0 or more, got {getattr(self, name)}")
        if not 0.0 <= self.cd_ema < 1.0:
            raise DpkitError("cd_ema must be in [0, 1)")
        if self.student_prediction not in ("auto", "sample", "v_prediction"):
            raise DpkitError("student_prediction must be auto, sample or v_prediction")
        if self.chain:
            if len(self.chain) < 2:
                raise DpkitError(f"chain needs the teacher's steps and a student's (e.g. [100, 50]), got {self.chain}")
            if min(self.chain) < 1 or any(b >= a for a, b in zip(self.chain, self.chain[1:])):
                raise DpkitError(f"chain must be positive step counts falling from stage to stage, got {self.chain}")
        else:
            ratio = self.start_steps // max(1, self.final_steps)
            if self.final_steps < 1 or self.start_steps % self.final_steps or ratio & (ratio - 1):
                raise DpkitError("progressive needs start_steps = final_steps * 2^k (e.g. 16 and 1) "
                                 "or an explicit chain")
        if self.temperature_from not in (0, 1):
            raise DpkitError(f"temperature_from must be 0 or 1 (1: seed's Algorithm 2), got {self.temperature_from}")
        if self.method == "staged" and not self.schedule:
            raise DpkitError("method 'staged' needs a schedule (see experiments/distill-staged-*.yaml)")
        if self.temperature <= 0 or self.t_init <= 0:
            raise DpkitError(f"temperature and t_init must be positive, got {self.temperature} and {self.t_init}")
