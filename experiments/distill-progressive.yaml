# The seed's "3a-1" (Alg. 1) as Salimans & Ho: halve the sampler's steps per stage, sample space.
# Not the seed's run: it distilled from 100 steps (100 -> 50 -> 25 -> 12 -> 6 -> 3 -> 1) with V4
# (0.2 data / 0.8 teacher in the time-critical run): experiments/distill-progressive-seed.yaml.
method: progressive
start_steps: 16
final_steps: 1
student_prediction: sample
loss: V1
epochs_per_stage: 15
