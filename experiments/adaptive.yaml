# Issue 7: adaptive inference vs fixed K at equal network evaluations per chunk, on the
# `smooth` store and on a copy thinned to leave a gap in the start region.
#   dpkit experiment experiments/adaptive.yaml --size small     # this 2-core CPU machine
#   dpkit experiment experiments/adaptive.yaml --size full      # a GPU
# The teacher and v-student are those of experiments/table-5.4.yaml (same configs).
# Read the outcome with benchmarks/adaptive.py (success inside / outside the gap).
name: adaptive
sizes:
  small: {unet_dims: [32, 64, 128], demos: 199, preset: tiny, train_steps: 15000, lr: 5.0e-4, episodes: 500,
          workers: 2, pd_steps: 1500, gap: [0.28, 0.40, 0.12, 0.30]}
  full:  {unet_dims: [256, 512, 1024], demos: 199, preset: chi2023, train_steps: 200000, lr: 1.0e-4, episodes: 1000,
          workers: 8, pd_steps: 0, gap: [0.28, 0.40, 0.12, 0.30]}
steps:
  - record: {name: smooth, env: {action_mode: ee_abs}, expert: smooth, episodes: "${demos}", seed: 0, workers: "${workers}"}
  - train:
      name: teacher
      data: smooth
      preset: "${preset}"
      obs: [state]
      seed: 0
      policy: {diffusion: {prediction_type: epsilon}, action_key: ee_target, unet: {down_dims: "${unet_dims}"}}
      train: {steps: "${train_steps}", lr: "${lr}"}
  - distill: {name: student, teacher: teacher, config: distill-progressive-v.yaml, steps_per_stage: "${pd_steps}"}
  # the thinned store: every demonstration whose cube starts in the gap is dropped
  - filter: {name: thinned, data: smooth, drop_start_box: "${gap}"}
  - train:
      name: thin-teacher
      data: thinned
      preset: "${preset}"
      obs: [state]
      seed: 0
      policy: {diffusion: {prediction_type: epsilon}, action_key: ee_target, unet: {down_dims: "${unet_dims}"}}
      train: {steps: "${train_steps}", lr: "${lr}"}
  # coverage: K from 2 to 10 by the distance to the demonstrated states (mean ~5 evaluations)
  - adapt: {name: cov, policy: teacher, adaptive: {source: coverage, base_steps: 2, max_steps: 10}}
  - adapt: {name: thin-cov, policy: thin-teacher, adaptive: {source: coverage, base_steps: 2, max_steps: 10}}
  # confidence (the seed's 3b): disagreement of two 1-step samples of the v-student
  - adapt: {name: conf, policy: teacher, prober: student/steps-1,
            adaptive: {source: confidence, base_steps: 2, max_steps: 10, probes: 2, probe_steps: 1,
                       disagreement_scale: 0.02}}
  # speed only: K fixed at 5, the robot slows down to half speed where coverage is poor
  - adapt: {name: speed, policy: teacher, adaptive: {source: coverage, base_steps: 5, max_steps: 5, min_speed: 0.5}}
  - eval:
      name: smooth-eval
      checkpoints: ["teacher@2", "teacher@5", "teacher@10", cov, conf, speed]
      episodes: "${episodes}"
      workers: "${workers}"
  - eval:
      name: thinned-eval
      checkpoints: ["thin-teacher@2", "thin-teacher@5", "thin-teacher@10", thin-cov]
      episodes: "${episodes}"
      workers: "${workers}"
  - report: {name: report, results: [smooth-eval, thinned-eval], title: "Adaptive vs fixed K (issue 7)"}
