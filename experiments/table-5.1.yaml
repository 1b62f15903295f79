# The seed's Table 5.1: a policy on RGB images vs one on segmentation images, K = 10.
#   dpkit experiment experiments/table-5.1.yaml --size small|full
name: table-5.1
sizes:
  # small: 5000 steps per image policy (a tiny RGB run of 5000 steps took 1229 s on 2 cores,
  # docs/policy.md; 15 000 would take about an hour each).
  small: {demos: 199, preset: tiny, train_steps: 5000, lr: 5.0e-4, episodes: 200, workers: 2}
  full:  {demos: 199, preset: chi2023, train_steps: 200000, lr: 1.0e-4, episodes: 1000, workers: 8}
steps:
  - record: {name: smooth, env: {action_mode: ee_abs}, expert: smooth, episodes: "${demos}", obs: [state, rgb, seg], seed: 0, workers: "${workers}"}
  - train: {name: rgb, data: smooth, preset: "${preset}", obs: [rgb], seed: 0,
            policy: {diffusion: {prediction_type: epsilon}, action_key: ee_target}, train: {steps: "${train_steps}", lr: "${lr}"}}
  - train: {name: seg, data: smooth, preset: "${preset}", obs: [seg], seed: 0,
            policy: {diffusion: {prediction_type: epsilon}, action_key: ee_target}, train: {steps: "${train_steps}", lr: "${lr}"}}
  - eval: {name: k10, checkpoints: [rgb, seg], steps: [10], names: [RGB-K10, segmentation-K10],
           episodes: "${episodes}", workers: "${workers}"}
  - report: {name: report, results: [k10], title: "Table 5.1: RGB vs segmentation images (K = 10)"}
