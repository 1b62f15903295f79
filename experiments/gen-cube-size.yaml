# Generalisation to other cube sizes (docs/generalisation.md): policies trained on the
# standard 5 cm cube with absolute or relative EE actions, evaluated on the standard cube,
# on smaller (4-4.5 cm) and on larger (5.5-6 cm) cubes; 3 training seeds each.
# One recording serves both: recorded in ee_rel mode, its 'action' holds the relative
# deltas and 'ee_target' the absolute targets. Evaluation seeds (1) differ from the
# recording seed (0). A third policy (absolute actions) is trained on cubes of 4-6 cm.
#   dpkit experiment experiments/gen-cube-size.yaml --size small|full|state [--dry-run]
# `state`: the same question with state observations (cube pose, no camera) and the tiny
# state policy of Table 5.4 (U-Net 32/64/128) at 4000 steps and 50 episodes per policy
# (150 per policy and condition over the 3 seeds): sized to fit a 2-core CPU in about 2.5 h.
name: gen-cube-size
sizes:
  small: {demos: 199, preset: tiny, obs: [rgb], record_obs: [state, rgb],
          train_steps: 15000, lr: 5.0e-4, episodes: 200, workers: 2, seeds: [0, 1, 2]}
  full:  {demos: 199, preset: chi2023, obs: [rgb], record_obs: [state, rgb],
          train_steps: 200000, lr: 1.0e-4, episodes: 1000, workers: 8, seeds: [0, 1, 2]}
  state: {demos: 199, preset: tiny, obs: [state], record_obs: [state],
          train_steps: 4000, lr: 5.0e-4, episodes: 50, workers: 2, seeds: [0, 1, 2]}
steps:
  - record: {name: demos, expert: smooth, episodes: "${demos}", obs: "${record_obs}", seed: 0, workers: "${workers}",
             env: {action_mode: ee_rel}}
  # "Trained varied": the same expert on cubes of 4-6 cm (the cube-size set), absolute actions.
  - record: {name: demos-varied, expert: smooth, episodes: "${demos}", obs: "${record_obs}", seed: 0,
             workers: "${workers}", env: {action_mode: ee_rel}, vary: [cube-size]}
  - train: {name: absolute, data: demos, preset: "${preset}", obs: "${obs}", seeds: "${seeds}",
            policy: {diffusion: {prediction_type: epsilon}, action_key: ee_target}, train: {steps: "${train_steps}", lr: "${lr}"}}
  - train: {name: relative, data: demos, preset: "${preset}", obs: "${obs}", seeds: "${seeds}",
            policy: {diffusion: {prediction_type: epsilon}, action_key: action}, train: {steps: "${train_steps}", lr: "${lr}"}}
  - train: {name: absolute-varied, data: demos-varied, preset: "${preset}", obs: "${obs}", seeds: "${seeds}",
            policy: {diffusion: {prediction_type: epsilon}, action_key: ee_target}, train: {steps: "${train_steps}", lr: "${lr}"}}
  - eval: {name: eval-5cm, checkpoints: [absolute, relative, absolute-varied], steps: [10], seed: 1,
           episodes: "${episodes}", workers: "${workers}"}
  - eval: {name: eval-smaller, checkpoints: [absolute, relative, absolute-varied], steps: [10], seed: 1,
           episodes: "${episodes}", workers: "${workers}", vary: [cube-small]}
  - eval: {name: eval-larger, checkpoints: [absolute, relative, absolute-varied], steps: [10], seed: 1,
           episodes: "${episodes}", workers: "${workers}", vary: [cube-large]}
  - report: {name: report, results: [eval-5cm, eval-smaller, eval-larger],
             title: "Generalisation: cube size, absolute vs relative EE actions, plain vs varied training (K = 10, 3 seeds)"}
