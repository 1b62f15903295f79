# A one-training-seed cut of gen-colour-shift.yaml, sized for one 2-core CPU session:
# an RGB and a segmentation policy trained on the plain task, and both again trained
# with colour + lighting variations as augmentation; relative EE actions (they lift the
# tiny RGB policy from 39.0 % to 55.0 % at 5000 steps, docs/policy.md). Each policy runs
# on the plain task, under a colour shift (cube and table colours drawn per episode) and
# under a lighting shift (light direction and intensity), on the same evaluation episodes
# (eval seed 1, recording seed 0), so every drop can be tested pairwise:
#   python benchmarks/shift.py OUT/eval-plain OUT/eval-colour OUT/eval-lighting
# Not here (see gen-colour-shift.yaml): 3 training seeds per policy, 15 000 steps.
#   dpkit experiment experiments/gen-colour-shift-1seed.yaml --size small|full [--dry-run]
# Costs measured here (2 cores, quiet): recording 199 demos with state, RGB and
# segmentation ~6 min at 2 workers, each tiny image policy 5000 steps ~21 min at
# 2 threads, 200 image episodes ~3-7 min at 2 workers (12 evaluations).
name: gen-colour-shift-1seed
sizes:
  small: {demos: 199, preset: tiny, train_steps: 5000, episodes: 200, workers: 2}
  full:  {demos: 199, preset: chi2023, train_steps: 200000, episodes: 1000, workers: 8}
steps:
  - record: {name: plain, expert: smooth, episodes: "${demos}", obs: [state, rgb, seg], seed: 0, workers: "${workers}",
             env: {action_mode: ee_rel}}
  - train: {name: rgb, data: plain, preset: "${preset}", obs: [rgb], seed: 0,
            policy: {diffusion: {prediction_type: epsilon}, action_key: action}, train: {steps: "${train_steps}", threads: 2}}
  - train: {name: seg, data: plain, preset: "${preset}", obs: [seg], seed: 0,
            policy: {diffusion: {prediction_type: epsilon}, action_key: action}, train: {steps: "${train_steps}", threads: 2}}
  - record: {name: varied, expert: smooth, episodes: "${demos}", obs: [state, rgb, seg], seed: 0, workers: "${workers}",
             env: {action_mode: ee_rel}, vary: [colour-shift, lighting]}
  - train: {name: rgb-varied, data: varied, preset: "${preset}", obs: [rgb], seed: 0,
            policy: {diffusion: {prediction_type: epsilon}, action_key: action}, train: {steps: "${train_steps}", threads: 2}}
  - train: {name: seg-varied, data: varied, preset: "${preset}", obs: [seg], seed: 0,
            policy: {diffusion: {prediction_type: epsilon}, action_key: action}, train: {steps: "${train_steps}", threads: 2}}
  - eval: {name: eval-plain, checkpoints: [rgb, seg, rgb-varied, seg-varied], steps: [10], seed: 1,
           episodes: "${episodes}", workers: "${workers}"}
  - eval: {name: eval-colour, checkpoints: [rgb, seg, rgb-varied, seg-varied], steps: [10], seed: 1,
           episodes: "${episodes}", workers: "${workers}", vary: [colour-shift]}
  - eval: {name: eval-lighting, checkpoints: [rgb, seg, rgb-varied, seg-varied], steps: [10], seed: 1,
           episodes: "${episodes}", workers: "${workers}", vary: [lighting]}
  # The plain segmentation policy again under the colour shift, its images drawn with class
  # colours (env seg_colors: class): every object in its default-task colour, whatever was drawn.
  - eval: {name: eval-colour-seg-class, checkpoints: [seg], steps: [10], seed: 1,
           episodes: "${episodes}", workers: "${workers}", vary: [colour-shift], env_overrides: {seg_colors: class}}
  - report: {name: report, results: [eval-plain, eval-colour, eval-lighting, eval-colour-seg-class],
             title: "RGB vs segmentation under colour and lighting shifts (K = 10, 1 training seed)"}
