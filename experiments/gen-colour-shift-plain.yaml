# The first, cheaper half of gen-colour-shift.yaml, sized for one 2-core CPU session:
# an RGB and a segmentation policy trained on the plain task (one training seed, relative
# EE actions, which lift the tiny RGB policy from 39.0 % to 55.0 % at 5000 steps,
# docs/policy.md), each evaluated on the plain task, under a colour shift (cube and table
# colours drawn per episode) and under a lighting shift (light direction and intensity).
# The same evaluation episodes in all three conditions (eval seed 1), so the drop from
# plain to shifted can be tested pairwise (benchmarks/paired.py).
# Not here (see gen-colour-shift.yaml): training with the variations, and 3 training seeds.
#   dpkit experiment experiments/gen-colour-shift-plain.yaml --size small|full [--dry-run]
# Costs measured here (2 cores): recording 199 demos with state, RGB and segmentation
# ~17 min at 2 workers, each tiny image policy 5000 steps 20-40 min at 2 threads alone,
# 200 image episodes ~7 min at 2 workers (6 evaluations).
name: gen-colour-shift-plain
sizes:
  small: {demos: 199, preset: tiny, train_steps: 5000, episodes: 200, workers: 2}
  full:  {demos: 199, preset: chi2023, train_steps: 200000, episodes: 1000, workers: 8}
steps:
  - record: {name: plain, expert: smooth, episodes: "${demos}", obs: [state, rgb, seg], seed: 0, workers: "${workers}",
             env: {action_mode: ee_rel}}
  - train: {name: rgb, data: plain, preset: "${preset}", obs: [rgb], seed: 0,
            policy: {action_key: action}, train: {steps: "${train_steps}", threads: 2}}
  - train: {name: seg, data: plain, preset: "${preset}", obs: [seg], seed: 0,
            policy: {action_key: action}, train: {steps: "${train_steps}", threads: 2}}
  - eval: {name: eval-plain, checkpoints: [rgb, seg], steps: [10], seed: 1,
           episodes: "${episodes}", workers: "${workers}"}
  - eval: {name: eval-colour, checkpoints: [rgb, seg], steps: [10], seed: 1,
           episodes: "${episodes}", workers: "${workers}", vary: [colour-shift]}
  - eval: {name: eval-lighting, checkpoints: [rgb, seg], steps: [10], seed: 1,
           episodes: "${episodes}", workers: "${workers}", vary: [lighting]}
  - report: {name: report, results: [eval-plain, eval-colour, eval-lighting],
             title: "RGB vs segmentation under colour and lighting shifts (K = 10, trained plain, 1 seed)"}
