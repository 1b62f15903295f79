# Generalisation under an appearance shift (docs/generalisation.md): RGB vs segmentation
# policies, trained on the plain task or with colour + lighting variations as augmentation,
# evaluated on the plain task, under a colour shift and under a lighting shift; 3 training
# seeds each, so the report gives the mean and spread across seeds beside every interval.
# Evaluation seeds (1) differ from the recording seed (0): a policy trained with variations
# never meets its own demonstrations' draws.
#   dpkit experiment experiments/gen-colour-shift.yaml --size small|full [--dry-run]
name: gen-colour-shift
sizes:
  small: {demos: 199, preset: tiny, train_steps: 15000, lr: 5.0e-4, episodes: 200, workers: 2, seeds: [0, 1, 2]}
  full:  {demos: 199, preset: chi2023, train_steps: 200000, lr: 1.0e-4, episodes: 1000, workers: 8, seeds: [0, 1, 2]}
steps:
  - record: {name: plain, env: {action_mode: ee_abs}, expert: smooth, episodes: "${demos}", obs: [state, rgb, seg], seed: 0, workers: "${workers}"}
  - record: {name: varied, env: {action_mode: ee_abs}, expert: smooth, episodes: "${demos}", obs: [state, rgb, seg], seed: 0, workers: "${workers}",
             vary: [colour-shift, lighting]}
  - train: {name: rgb-plain, data: plain, preset: "${preset}", obs: [rgb], seeds: "${seeds}",
            policy: {diffusion: {prediction_type: epsilon}, action_key: ee_target}, train: {steps: "${train_steps}", lr: "${lr}"}}
  - train: {name: seg-plain, data: plain, preset: "${preset}", obs: [seg], seeds: "${seeds}",
            policy: {diffusion: {prediction_type: epsilon}, action_key: ee_target}, train: {steps: "${train_steps}", lr: "${lr}"}}
  - train: {name: rgb-varied, data: varied, preset: "${preset}", obs: [rgb], seeds: "${seeds}",
            policy: {diffusion: {prediction_type: epsilon}, action_key: ee_target}, train: {steps: "${train_steps}", lr: "${lr}"}}
  - train: {name: seg-varied, data: varied, preset: "${preset}", obs: [seg], seeds: "${seeds}",
            policy: {diffusion: {prediction_type: epsilon}, action_key: ee_target}, train: {steps: "${train_steps}", lr: "${lr}"}}
  - eval: {name: eval-plain, checkpoints: [rgb-plain, seg-plain, rgb-varied, seg-varied], steps: [10], seed: 1,
           episodes: "${episodes}", workers: "${workers}"}
  - eval: {name: eval-colour, checkpoints: [rgb-plain, seg-plain, rgb-varied, seg-varied], steps: [10], seed: 1,
           episodes: "${episodes}", workers: "${workers}", vary: [colour-shift]}
  - eval: {name: eval-lighting, checkpoints: [rgb-plain, seg-plain, rgb-varied, seg-varied], steps: [10], seed: 1,
           episodes: "${episodes}", workers: "${workers}", vary: [lighting]}
  - report: {name: report, results: [eval-plain, eval-colour, eval-lighting],
             title: "Generalisation: RGB vs segmentation under colour and lighting shifts (K = 10, 3 seeds)"}
