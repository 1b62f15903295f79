# The seed's Table 5.4: at K = 2 (and 1) -- the undistilled teacher, temperature without
# scaling (Dest1), staged configs 1 and 2 (Dest2), progressive (Dest3), and consistency.
# Beside ours, the seed's recipes as the seed ran them (issue 31): Dest3 from the teacher's
# 100 steps in sample space with V4 0.2 / 0.8 (distill-progressive-seed.yaml; its 3-step student,
# after five stages, at K = 2 as the seed evaluated it), and the temperature schedule counted
# from s = 1 (T = 1, 0.67, 0.5) beside dpkit's s = 0 (T = 2, 1, 0.67).
#   dpkit experiment experiments/table-5.4.yaml --size small     # this 2-core CPU machine
#   dpkit experiment experiments/table-5.4.yaml --size full      # a GPU: the seed's sizes
name: table-5.4
sizes:
  # full: the seed's epoch counts. small (2-core CPU): progressive 1500 iterations per stage
  # (the first, which also re-parametrises eps -> sample, twice that), consistency 6000;
  # the temperature family at 0.047 x the seed's epochs = 1000 iterations per 50 epochs.
  # The seed's recipes add at small size: dest3-seed 6 stages x pd_steps = 9000 iterations (dest3-pd:
  # 7500), two or three teacher passes each, about 1.3x dest3-pd's time (~15-20 min alone on
  # 2 cores); the two temperature students 3 x 1000 iterations each (~4 min each, as Dest1);
  # five more 500-episode evaluations at K <= 3 (step `seed`).
  small: {unet_dims: [32, 64, 128], demos: 199, preset: tiny, train_steps: 15000, lr: 5.0e-4, episodes: 500, workers: 2,
          pd_steps: 1500, cd_steps: 6000, epochs_scale: 0.047}
  full:  {unet_dims: [256, 512, 1024], demos: 199, preset: chi2023, train_steps: 200000, lr: 1.0e-4, episodes: 1000, workers: 8,
          pd_steps: 0, cd_steps: 0, epochs_scale: 1.0}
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
  - distill: {name: dest3-pd, teacher: teacher, config: distill-progressive.yaml, steps_per_stage: "${pd_steps}"}
  - distill: {name: consistency, teacher: teacher, config: distill-consistency.yaml, steps_per_stage: "${cd_steps}"}
  # Beyond the seed: the progressive chain with a v-prediction student (dpkit's default).
  - distill: {name: dest3-v, teacher: teacher, config: distill-progressive-v.yaml, steps_per_stage: "${pd_steps}"}
  - distill: {name: dest1, teacher: teacher, config: distill-temperature.yaml, scale_temperature: false,
              epochs_scale: "${epochs_scale}"}
  - distill: {name: dest2-c1, teacher: teacher, config: distill-staged-config1.yaml, epochs_scale: "${epochs_scale}"}
  - distill: {name: dest2-c2, teacher: teacher, config: distill-staged-config2.yaml, epochs_scale: "${epochs_scale}"}
  # The seed's recipes as the seed ran them, beside ours.
  - distill: {name: dest3-seed, teacher: teacher, config: distill-progressive-seed.yaml, steps_per_stage: "${pd_steps}"}
  - distill: {name: temperature, teacher: teacher, config: distill-temperature.yaml, epochs_scale: "${epochs_scale}"}
  - distill: {name: temperature-seed, teacher: teacher, config: distill-temperature-seed.yaml,
              epochs_scale: "${epochs_scale}"}
  - eval:
      name: k10
      checkpoints: [teacher]
      steps: [10]
      names: [teacher-K10]
      episodes: "${episodes}"
      workers: "${workers}"
  - eval:
      name: k2
      checkpoints: [teacher, dest1, dest2-c1, dest2-c2, dest3-pd/steps-2, consistency]
      steps: [2]
      names: [original-K2, dest1-K2, dest2-c1-K2, dest2-c2-K2, dest3-K2, consistency-K2]
      episodes: "${episodes}"
      workers: "${workers}"
  - eval:
      name: k1
      checkpoints: [teacher, dest3-pd, consistency]
      steps: [1]
      names: [original-K1, dest3-K1, consistency-K1]
      episodes: "${episodes}"
      workers: "${workers}"
  # The eps-students (temperature, staged) at one step: expected to fail (eps -> x0 at the
  # last timestep amplifies errors), measured rather than assumed.
  - eval:
      name: k1-eps
      checkpoints: [dest1, dest2-c1, dest2-c2]
      steps: [1]
      names: [dest1-K1, dest2-c1-K1, dest2-c2-K1]
      episodes: "${episodes}"
      workers: "${workers}"
  - eval:
      name: v
      checkpoints: ["dest3-v/steps-2@2", "dest3-v@1"]
      names: [dest3-v-K2, dest3-v-K1]
      episodes: "${episodes}"
      workers: "${workers}"
  # dest3-seed/steps-3 at K = 2 is the seed's Dest3 of Table 5.4 (and at K = 3 on its own grid);
  # dest3-seed at K = 1 its "Dest3 - 1 step" (Table 5.5).
  - eval:
      name: seed
      checkpoints: ["dest3-seed/steps-3@2", "dest3-seed/steps-3@3", "dest3-seed@1", "temperature@2",
                    "temperature-seed@2"]
      names: [dest3-seed-K2, dest3-seed-K3, dest3-seed-K1, temperature-K2, temperature-seed-K2]
      episodes: "${episodes}"
      workers: "${workers}"
  - report: {name: report, results: [k10, k2, k1, k1-eps, v, seed], title: "Table 5.4: distillation to 2 and 1 steps"}
