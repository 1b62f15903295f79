# The seed's "3a-2" with its Algorithm 2 as written: stages s = 1..S, T_s = T_init / (s + 1),
# T_init = 2 (lines 6 and 8), i.e. T = 1, 0.67, 0.5 for S = 3; 50 epochs per stage, eps space
# (V3, 0.5 / 0.5). experiments/distill-temperature.yaml counts s from 0 (T = 2, 1, 0.67), which
# starts at the "initial temperature" T_init the seed's prose and Table 5.3 name; the seed's
# pseudo-code never uses T = 2 (docs/distillation.md). Everything else as distill-temperature.yaml
# (the weight average included), so that the pair differs in the numbering only.
method: temperature
t_init: 2.0
stages: 3
temperature_from: 1
epochs_per_stage: 50
scale_temperature: true
eval_steps: 2
