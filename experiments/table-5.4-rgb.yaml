# Issue 6's second acceptance: Table 5.4 for the tiny RGB policy -- the teacher at K = 10, 2, 1
# and every distillation method at 2 and 1 steps, on 500 seeded episodes.
# The teacher acts with relative EE actions (the 'action' key of an ee_rel recording) and trains
# 30 000 steps: that lifts the tiny RGB policy to 80.5 % (docs/policy.md, "Six times the training").
#   dpkit experiment experiments/table-5.4-rgb.yaml --size small     # 2-core CPU: a long day (below)
#   dpkit experiment experiments/table-5.4-rgb.yaml --size full      # a GPU: the seed's sizes
# Costs measured here (2 cores, alone): recording 199 RGB demos ~7 min at 2 workers, the teacher
# 30 000 steps 1 h 52 min at 2 threads, a progressive RGB chain at 1000 iterations per stage
# 22 min, 500 RGB episodes 4.5-8 min at 2 workers. The progressive rows of docs/distillation.md
# ("With the 78 % teacher") were made by the equivalent direct commands given there, on a store
# recorded with the same expert and seed (runs/gcs/plain.zarr, which also holds segmentation).
# The staged rows (dest2-c1, dest2-c2; "The staged students") came from a retrained teacher of the
# same recipe on a slower day: teacher 2 h 57 min, config 1 17 min, config 2 38 min, 500 RGB
# episodes 11-14 min at 2 workers.
name: table-5.4-rgb
sizes:
  small: {demos: 199, preset: tiny, train_steps: 30000, episodes: 500, workers: 2,
          pd_steps: 1000, cd_steps: 4000, epochs_scale: 0.047}
  full:  {demos: 199, preset: chi2023, train_steps: 200000, episodes: 1000, workers: 8,
          pd_steps: 0, cd_steps: 0, epochs_scale: 1.0}
steps:
  - record: {name: smooth-rgb, expert: smooth, episodes: "${demos}", obs: [state, rgb], seed: 0, workers: "${workers}",
             env: {action_mode: ee_rel}}
  - train: {name: teacher, data: smooth-rgb, preset: "${preset}", obs: [rgb], seed: 0,
            policy: {diffusion: {prediction_type: epsilon}, action_key: action}, train: {steps: "${train_steps}"}}
  - distill: {name: dest3-v, teacher: teacher, config: distill-progressive-v.yaml, steps_per_stage: "${pd_steps}"}
  - distill: {name: dest3-pd, teacher: teacher, config: distill-progressive.yaml, steps_per_stage: "${pd_steps}"}
  - distill: {name: consistency, teacher: teacher, config: distill-consistency.yaml, steps_per_stage: "${cd_steps}"}
  - distill: {name: dest1, teacher: teacher, config: distill-temperature.yaml, scale_temperature: false,
              epochs_scale: "${epochs_scale}"}
  - distill: {name: dest2-c1, teacher: teacher, config: distill-staged-config1.yaml, epochs_scale: "${epochs_scale}"}
  - distill: {name: dest2-c2, teacher: teacher, config: distill-staged-config2.yaml, epochs_scale: "${epochs_scale}"}
  - eval: {name: k-teacher, checkpoints: [teacher], steps: [10, 2, 1], episodes: "${episodes}", workers: "${workers}"}
  - eval:
      name: k2
      checkpoints: [dest1, dest2-c1, dest2-c2, dest3-pd/steps-2, "dest3-v/steps-2@2", consistency]
      steps: [2]
      names: [dest1-K2, dest2-c1-K2, dest2-c2-K2, dest3-K2, dest3-v-K2, consistency-K2]
      episodes: "${episodes}"
      workers: "${workers}"
  - eval:
      name: k1
      checkpoints: [dest3-pd, "dest3-v@1", consistency]
      steps: [1]
      names: [dest3-K1, dest3-v-K1, consistency-K1]
      episodes: "${episodes}"
      workers: "${workers}"
  - report: {name: report, results: [k-teacher, k2, k1], title: "Table 5.4 for the tiny RGB policy: distillation to 2 and 1 steps"}
