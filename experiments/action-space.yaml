# Absolute vs relative end-effector actions on the smooth expert's data (issue 4's state
# goal; docs/policy.md). One recording in ee_rel mode serves both policies: its 'action'
# holds the relative deltas, 'ee_target' the absolute targets. Same network, training and
# evaluation episodes (seed 0, the episodes of Table 5.2 and 5.4) for both.
#   dpkit experiment experiments/action-space.yaml --size small|full [--dry-run]
# The relative policy trained for 30 000 steps (the run that meets issue 4's smooth-data goal)
# is one `dpkit train` on this recipe's store: the command is in docs/policy.md.
name: action-space
sizes:
  small: {unet_dims: [32, 64, 128], demos: 199, preset: tiny, train_steps: 15000, lr: 5.0e-4, episodes: 200, workers: 2}
  full:  {unet_dims: [256, 512, 1024], demos: 199, preset: chi2023, train_steps: 200000, lr: 1.0e-4, episodes: 1000, workers: 8}
steps:
  - record: {name: demos, expert: smooth, episodes: "${demos}", seed: 0, workers: "${workers}",
             env: {action_mode: ee_rel}}
  - train: {name: absolute, data: demos, preset: "${preset}", obs: [state], seed: 0,
            policy: {diffusion: {prediction_type: epsilon}, action_key: ee_target, unet: {down_dims: "${unet_dims}"}},
            train: {steps: "${train_steps}", lr: "${lr}"}}
  - train: {name: relative, data: demos, preset: "${preset}", obs: [state], seed: 0,
            policy: {diffusion: {prediction_type: epsilon}, action_key: action, unet: {down_dims: "${unet_dims}"}},
            train: {steps: "${train_steps}", lr: "${lr}"}}
  - eval: {name: k10, checkpoints: [absolute, relative], steps: [10], names: [absolute-K10, relative-K10],
           episodes: "${episodes}", workers: "${workers}"}
  - report: {name: report, results: [k10], title: "Absolute vs relative EE actions on smooth demonstrations (K = 10)"}
