# Three training seeds of the plain RGB and segmentation policies of
# gen-colour-shift-1seed.yaml (same recording: 199 smooth demonstrations, seed 0, relative
# EE actions; same training: tiny preset, 5000 steps, 2 threads), each evaluated on the
# plain task, under a lighting shift and under a colour shift (eval seed 1, 200 episodes,
# K = 10). The question: is segmentation's robustness to light (54.5 % kept where RGB fell
# to 23.0 % in the one-seed run) a property of the observation, or the luck of one seed?
#   dpkit experiment experiments/gen-colour-shift-3seed.yaml --size small|full [--dry-run]
# `--size seeds-1-2` trains and evaluates seeds 1 and 2 only: seed 0 of this recipe is the
# one-seed run's `rgb` and `seg` policy (benchmarks/results/gen_colour_shift_1seed.json),
# and benchmarks/seeds_shift.py joins the two into the three-seed table. Run afterwards
# with `--size small` into the same --out, the runner keeps the recording, the trained
# seeds 1-2 and their evaluations, and trains and evaluates only seed 0 (all three seeds
# then come from one install; docs/foundation.md "Determinism").
# Costs measured here (2 cores, quiet): recording ~6 min, each training ~21 min,
# 200 image episodes ~3-7 min at 2 workers.
name: gen-colour-shift-3seed
sizes:
  small:     {demos: 199, preset: tiny, train_steps: 5000, episodes: 200, workers: 2, seeds: [0, 1, 2]}
  seeds-1-2: {demos: 199, preset: tiny, train_steps: 5000, episodes: 200, workers: 2, seeds: [1, 2]}
  full:      {demos: 199, preset: chi2023, train_steps: 200000, episodes: 1000, workers: 8, seeds: [0, 1, 2]}
steps:
  - record: {name: plain, expert: smooth, episodes: "${demos}", obs: [state, rgb, seg], seed: 0, workers: "${workers}",
             env: {action_mode: ee_rel}}
  - train: {name: rgb, data: plain, preset: "${preset}", obs: [rgb], seeds: "${seeds}",
            policy: {diffusion: {prediction_type: epsilon}, action_key: action}, train: {steps: "${train_steps}", threads: 2}}
  - train: {name: seg, data: plain, preset: "${preset}", obs: [seg], seeds: "${seeds}",
            policy: {diffusion: {prediction_type: epsilon}, action_key: action}, train: {steps: "${train_steps}", threads: 2}}
  - eval: {name: eval-plain, checkpoints: [rgb, seg], steps: [10], seed: 1,
           episodes: "${episodes}", workers: "${workers}"}
  - eval: {name: eval-lighting, checkpoints: [rgb, seg], steps: [10], seed: 1,
           episodes: "${episodes}", workers: "${workers}", vary: [lighting]}
  - eval: {name: eval-colour, checkpoints: [rgb, seg], steps: [10], seed: 1,
           episodes: "${episodes}", workers: "${workers}", vary: [colour-shift]}
  - report: {name: report, results: [eval-plain, eval-lighting, eval-colour],
             title: "RGB vs segmentation under lighting and colour shifts (K = 10, 3 training seeds)"}
