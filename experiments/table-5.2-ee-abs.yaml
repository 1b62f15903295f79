# The seed's Table 5.2: 'good' (smooth) vs 'bad' (grid) demonstrations, with the data-quality
# scores beside the success rates (K = 10) -- on the old defaults (absolute EE targets,
# epsilon prediction, lr 5e-4), as docs/results.md's Table 5.2 ran (one training each).
# experiments/table-5.2.yaml is the same comparison on the current defaults, 3 training seeds.
name: table-5.2-ee-abs
sizes:
  small: {unet_dims: [32, 64, 128], demos: 199, preset: tiny, train_steps: 15000, lr: 5.0e-4, episodes: 200, workers: 2}
  full:  {unet_dims: [256, 512, 1024], demos: 199, preset: chi2023, train_steps: 200000, lr: 1.0e-4, episodes: 1000, workers: 8}
steps:
  - record: {name: smooth, env: {action_mode: ee_abs}, expert: smooth, episodes: "${demos}", seed: 0, workers: "${workers}"}
  - record: {name: grid, env: {action_mode: ee_abs}, expert: grid, episodes: "${demos}", seed: 0, workers: "${workers}"}
  - score: {name: scores, data: [smooth, grid]}
  - train: {name: good, data: smooth, preset: "${preset}", obs: [state], seed: 0,
            policy: {diffusion: {prediction_type: epsilon}, action_key: ee_target, unet: {down_dims: "${unet_dims}"}},
            train: {steps: "${train_steps}", lr: "${lr}"}}
  - train: {name: bad, data: grid, preset: "${preset}", obs: [state], seed: 0,
            policy: {diffusion: {prediction_type: epsilon}, action_key: ee_target, unet: {down_dims: "${unet_dims}"}},
            train: {steps: "${train_steps}", lr: "${lr}"}}
  - eval: {name: k10, checkpoints: [good, bad], steps: [10], names: [good-smooth-K10, bad-grid-K10],
           episodes: "${episodes}", workers: "${workers}"}
  - report: {name: report, results: [k10], scores: [scores],
             title: "Table 5.2: good vs bad demonstrations (K = 10), data-quality scores beside"}
