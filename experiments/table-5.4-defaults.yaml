# The seed's Table 5.4 on dpkit's current defaults (relative EE actions, x0 prediction, lr 1e-3,
# the tiny state U-Net): each student distilled from its own training seed's teacher, judged at
# K = 2 and 1 on the normal push task, 500 seeded episodes per row. The old-defaults table of
# docs/results.md (absolute EE targets, an eps-teacher) is experiments/table-5.4.yaml.
#   dpkit experiment experiments/table-5.4-defaults.yaml --size small --out runs/table-5.4-defaults-small --publish benchmarks/results
#   dpkit experiment experiments/table-5.4-defaults.yaml --size small --set seed=1 --out runs/table-5.4-defaults-small-seed1 --publish benchmarks/results
#   (and seed=2): the same demonstrations and evaluation episodes, another training seed.
# Students: the seed's Dest3 as the seed ran it (distill-progressive-seed.yaml: sample space,
# V4 0.2 hard / 0.8 teacher, 100 -> 1 in six stages; its 3-step stage at K = 2 is the seed's
# "Dest3 - 2 steps"); dpkit's default progressive student (16 -> 1, EMA) at 0.02 x the seed's
# epochs -- about a twentieth of the teacher's training time, the issue's cost goal is 10 %;
# consistency; temperature without scaling (Dest1); the staged configs 1 and 2 (Dest2); the
# temperature schedule counted from s = 0 (dpkit, T = 2, 1, 0.67) and from s = 1 (the seed's
# Algorithm 2, T = 1, 0.67, 0.5). The seed's students other than progressive at 0.1 x its epochs
# (the temperature family at 0.047 x, as the old table). About 55 min per training seed here.
name: table-5.4-defaults
sizes:
  small: {seed: 0, unet_dims: [32, 64, 128], demos: 199, preset: tiny, train_steps: 15000, episodes: 500, workers: 2,
          student_scale: 0.02, seed_scale: 0.1, temp_scale: 0.047}
  full:  {seed: 0, unet_dims: [256, 512, 1024], demos: 199, preset: chi2023, train_steps: 200000, episodes: 1000, workers: 8,
          student_scale: 1.0, seed_scale: 1.0, temp_scale: 1.0}
steps:
  - record: {name: smooth, expert: smooth, episodes: "${demos}", seed: 0, workers: "${workers}"}
  - train: {name: teacher, data: smooth, preset: "${preset}", obs: [state], seed: "${seed}",
            policy: {unet: {down_dims: "${unet_dims}"}}, train: {steps: "${train_steps}"}}
  - distill: {name: student, teacher: teacher, epochs_scale: "${student_scale}", seed: "${seed}"}
  - distill: {name: dest3, teacher: teacher, config: distill-progressive-seed.yaml, epochs_scale: "${seed_scale}",
              seed: "${seed}"}
  - distill: {name: cd, teacher: teacher, config: distill-consistency.yaml, epochs_scale: "${seed_scale}", seed: "${seed}"}
  - distill: {name: dest1, teacher: teacher, config: distill-temperature.yaml, scale_temperature: false,
              epochs_scale: "${temp_scale}", seed: "${seed}"}
  - distill: {name: dest2-c1, teacher: teacher, config: distill-staged-config1.yaml, epochs_scale: "${temp_scale}",
              seed: "${seed}"}
  - distill: {name: dest2-c2, teacher: teacher, config: distill-staged-config2.yaml, epochs_scale: "${temp_scale}",
              seed: "${seed}"}
  - distill: {name: temperature, teacher: teacher, config: distill-temperature.yaml, epochs_scale: "${temp_scale}",
              seed: "${seed}"}
  - distill: {name: temperature-seed, teacher: teacher, config: distill-temperature-seed.yaml,
              epochs_scale: "${temp_scale}", seed: "${seed}"}
  - eval: {name: k10, checkpoints: ["teacher@10"], names: [teacher-K10], episodes: "${episodes}", workers: "${workers}"}
  # dpkit's student first: the issue's distillation goals (2 steps >= 97 %, 1 step >= 95 % of the teacher)
  - eval: {name: k-student, checkpoints: ["student/steps-2@2", "student@1"], names: [student-K2, student-K1],
           episodes: "${episodes}", workers: "${workers}"}
  - eval: {name: k2, checkpoints: ["teacher@2", "dest3/steps-3@2", "cd@2", "dest1@2", "dest2-c1@2", "dest2-c2@2",
                                   "temperature@2", "temperature-seed@2"],
           names: [original-K2, dest3-K2, consistency-K2, dest1-K2, dest2-c1-K2, dest2-c2-K2, temperature-K2,
                   temperature-seed-K2],
           episodes: "${episodes}", workers: "${workers}"}
  - eval: {name: k1, checkpoints: ["teacher@1", "dest3@1", "cd@1"], names: [original-K1, dest3-K1, consistency-K1],
           episodes: "${episodes}", workers: "${workers}"}
  - report: {name: report, results: [k10, k-student, k2, k1],
             title: "Table 5.4 (current defaults): distillation to 2 and 1 steps"}
