# Consistency distillation as in Consistency Policy (Prasad et al. 2024): one student, sampled at 1 or 3 steps.
method: consistency
cd_grid: 20
cd_ema: 0.95
cd_steps: 1
epochs_per_stage: 30
