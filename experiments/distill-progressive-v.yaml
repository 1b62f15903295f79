# Progressive distillation with a v-prediction student (Salimans & Ho's own choice) and
# the v-loss (V2, SNR + 1). An eps-teacher's weights read as v give x0 = alpha z - sigma v,
# already right at low noise (alpha ~ 1), so the first stage only has to learn the high-noise
# end; a sample-space student starts wrong everywhere (docs/distillation.md).
method: progressive
start_steps: 16
final_steps: 1
student_prediction: v_prediction
loss: V2
epochs_per_stage: 15
