# The seed's Table 5.5: the time-critical task. 400 joint-angle demonstrations within 5 s of
# simulated time; the policy's latency is charged to the clock; teacher at 1 step vs the
# progressive student (80 % teacher weight, V4) at 1 and 2 steps.
name: table-5.5
sizes:
  # Latency: the seed's RTX-3080 times (~0.053 s per chunk) as a fixed charge, so that
  # the result does not depend on this CPU; `latency: measured` charges real wall time.
  small: {unet_dims: [32, 64, 128], demos: 400, preset: tiny, train_steps: 15000, lr: 5.0e-4, episodes: 500, workers: 2,
          epochs_scale: 0.1, latency: fixed, latency_s: 0.053}
  full:  {unet_dims: [256, 512, 1024], demos: 400, preset: chi2023, train_steps: 200000, lr: 1.0e-4, episodes: 1000, workers: 8,
          epochs_scale: 1.0, latency: measured, latency_s: 0.0}
steps:
  - record: {name: demos, variant: time-critical, expert: fast, episodes: "${demos}", seed: 0,
             workers: "${workers}"}
  - train: {name: teacher, data: demos, preset: "${preset}", obs: [state], seed: 0,
            policy: {diffusion: {prediction_type: epsilon}, unet: {down_dims: "${unet_dims}"}}, train: {steps: "${train_steps}", lr: "${lr}"}}
  - distill: {name: dest3, teacher: teacher, config: distill-progressive.yaml, loss: V4,
              hard_weight: 0.2, soft_weight: 0.8, epochs_scale: "${epochs_scale}"}
  - eval: {name: tc, checkpoints: ["teacher@1", dest3, dest3/steps-2],
           names: [original-K1, dest3-1-step, dest3-2-steps], variant: time-critical,
           latency: "${latency}", fixed_latency_s: "${latency_s}", episodes: "${episodes}", workers: "${workers}"}
  # Beyond the seed: the same chain with a v-prediction student and the v-loss
  # (experiments/distill-progressive-v.yaml), which keeps the teacher's open-loop accuracy
  # down to one step on the push task (docs/distillation.md).
  - distill: {name: pd-v, teacher: teacher, config: distill-progressive-v.yaml, epochs_scale: "${epochs_scale}"}
  - eval: {name: tc-v, checkpoints: [pd-v, pd-v/steps-2], names: [pd-v-1-step, pd-v-2-steps],
           variant: time-critical, latency: "${latency}", fixed_latency_s: "${latency_s}",
           episodes: "${episodes}", workers: "${workers}"}
  # Reference, not in the seed's table: what the teacher does at K = 10 when thinking is free.
  - eval: {name: tc-ref, checkpoints: ["teacher@10"], names: [teacher-K10-no-latency], variant: time-critical,
           latency: none, episodes: "${episodes}", workers: "${workers}"}
  - report: {name: report, results: [tc, tc-v, tc-ref], title: "Table 5.5: time-critical push (5 s)"}
