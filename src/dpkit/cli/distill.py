"""dpkit distill TEACHER --method progressive|temperature|staged|consistency [--config RECIPE] --out DIR"""

from __future__ import annotations

from dpkit.distill.config import DistillConfig
from dpkit.distill.run import distill

Config = DistillConfig
POSITIONAL = "teacher"
USAGE = "TEACHER --out DIR [--method progressive|temperature|staged|consistency] [--config RECIPE.yaml] " \
        "[--steps_per_stage N] [--overwrite] [--device auto|cpu|cuda[:N]|mps]"


def run(cfg: DistillConfig) -> int:
    r = distill(cfg)
    share = r["percent_of_teacher_training"]
    extra = f" ({share:.0f} % of the teacher's training time)" if share is not None else ""
    print(f"{r['method']} student with {r['default_steps']} step(s) in {r['out']}: "
          f"distilled in {r['seconds']:.0f} s{extra}, final loss {r['final_loss']:.5f}")
    return 0
