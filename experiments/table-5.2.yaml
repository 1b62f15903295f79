# The seed's Table 5.2 on dpkit's current defaults (relative EE actions, x0 prediction, lr 1e-3,
# the tiny state U-Net): 'good' (smooth) vs 'bad' (grid) demonstrations, the data-quality scores
# beside the success rates (K = 10), 500 seeded episodes per policy. The old-defaults run of
# docs/results.md is experiments/table-5.2-ee-abs.yaml.
#   dpkit experiment experiments/table-5.2.yaml --size small --out runs/table-5.2-small --publish benchmarks/results
#   dpkit experiment experiments/table-5.2.yaml --size small --set seed=1 --out runs/table-5.2-small-seed1 --publish benchmarks/results
#   (and seed=2): the same demonstrations and evaluation episodes, another training seed.
# About 40 min per training seed here (two 15 000-step trainings, two 500-episode evaluations).
name: table-5.2
sizes:
  small: {seed: 0, unet_dims: [32, 64, 128], demos: 199, preset: tiny, train_steps: 15000, episodes: 500, workers: 2}
  full:  {seed: 0, unet_dims: [256, 512, 1024], demos: 199, preset: chi2023, train_steps: 200000, episodes: 1000, workers: 8}
steps:
  - record: {name: smooth, expert: smooth, episodes: "${demos}", seed: 0, workers: "${workers}"}
  - record: {name: grid, expert: grid, episodes: "${demos}", seed: 0, workers: "${workers}"}
  - score: {name: scores, data: [smooth, grid], names: [smooth, grid]}
  - train: {name: good, data: smooth, preset: "${preset}", obs: [state], seed: "${seed}",
            policy: {unet: {down_dims: "${unet_dims}"}}, train: {steps: "${train_steps}"}}
  - train: {name: bad, data: grid, preset: "${preset}", obs: [state], seed: "${seed}",
            policy: {unet: {down_dims: "${unet_dims}"}}, train: {steps: "${train_steps}"}}
  - eval: {name: k10, checkpoints: [good, bad], steps: [10], names: [smooth, grid],
           episodes: "${episodes}", workers: "${workers}"}
  - report: {name: report, results: [k10], scores: [scores],
             title: "Table 5.2 (current defaults): good vs bad demonstrations (K = 10), data-quality scores beside"}
