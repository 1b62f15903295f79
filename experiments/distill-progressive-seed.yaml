# The seed's "Dest3" ("3a-1", §5.5.1.6, Alg. 1; Tables 5.4 and 5.5) as the seed ran it:
# a sample-space student, loss V4 = 0.2 |x0 - x^|^2 + 0.8 |x~ - x^|^2 (§5.5.5.2 Anp5: 80 % from
# the teacher), 15 epochs per stage, no longer first stage, no weight average, from the teacher's
# 100 steps halved with floor (Alg. 1 lines 2, 20: T <- floor(T/2)) down to 1:
#   100 -> 50 -> 25 -> 12 -> 6 -> 3 -> 1.
# Every stage's student is kept: steps-3 after five stages is the seed's "Dest3" of Table 5.4
# and "Dest3 - 2 steps" of Table 5.5 (a 3-step student the seed evaluated at K = 2), the final
# one after six stages its "Dest3 - 1 step" (Table 5.5). Table 5.4's own Dest3 used Alg. 1's
# 0.5 / 0.5 weights: --hard_weight 0.5 --soft_weight 0.5.
# 25 -> 12 and 3 -> 1 do not halve: there a student step regresses the teacher's DDIM path
# through the teacher's grid points between its t and t' (2-3 teacher steps, docs/distillation.md).
# Still not the seed's: both networks get the same timestep (the seed's student gets t/2), and
# the soft target is that DDIM path (Salimans & Ho), not the teacher's one-shot x0 at t.
# dpkit's default differs: a v-prediction student, V2 (SNR + 1), 16 -> 8 -> 4 -> 2 -> 1, a
# weight average per stage and a twice as long first stage (experiments/distill-progressive-v.yaml).
method: progressive
chain: [100, 50, 25, 12, 6, 3, 1]
student_prediction: sample
loss: V4
hard_weight: 0.2
soft_weight: 0.8
temperature: 1.0
epochs_per_stage: 15
first_stage_factor: 1.0
ema: 0.0
