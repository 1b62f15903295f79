# The seed's "3a-2" (Alg. 2): T_s = T_init / (s + 1), T_init = 2, 50 epochs per stage, eps space (V3).
# Deviation: stages count from s = 0 (T = 2, 1, 0.67); the seed's Alg. 2 counts s = 1..S (T = 1, 0.67,
# 0.5): temperature_from: 1, experiments/distill-temperature-seed.yaml.
# scale_temperature: false gives the seed's "Dest1" (3 stages, temperature held at T_init).
method: temperature
t_init: 2.0
stages: 3
epochs_per_stage: 50
scale_temperature: true
eval_steps: 2
