# The seed's "3a-1" (Alg. 1) as Salimans & Ho: halve the sampler's steps per stage, sample space.
method: progressive
start_steps: 16
final_steps: 1
student_prediction: sample
loss: V1
epochs_per_stage: 15
