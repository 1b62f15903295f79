# The seed's Table 5.1 on dpkit's current defaults (relative EE actions, x0 prediction, the
# preset's lr): a policy on RGB images vs one on segmentation images, K = 10, 500 seeded
# episodes per policy. The old-defaults run of docs/results.md is experiments/table-5.1.yaml.
#   dpkit experiment experiments/table-5.1-defaults.yaml --size small --out runs/table-5.1-defaults-small --publish benchmarks/results
#   dpkit experiment experiments/table-5.1-defaults.yaml --size small --set seed=1 --out runs/table-5.1-defaults-small-seed1 --publish benchmarks/results
#   (and seed=2): the same demonstrations and evaluation episodes, another training seed.
# Cost here (2 cores, AVX-512 EPYC): the recording ~15 min (once: every training seed records
# with seed 0, so a copy of seed 0's smooth.zarr in OUT skips it), each 15 000-step image
# training 50-53 min (about 300 samples/s), each 500-episode image evaluation 7-8 min -> about
# 2 h per training seed; meant for a GPU machine (--size full) or a long CPU run.
name: table-5.1-defaults
sizes:
  small: {seed: 0, demos: 199, preset: tiny, train_steps: 15000, episodes: 500, workers: 2}
  full:  {seed: 0, demos: 199, preset: chi2023, train_steps: 200000, episodes: 1000, workers: 8}
steps:
  - record: {name: smooth, expert: smooth, episodes: "${demos}", obs: [state, rgb, seg], seed: 0, workers: "${workers}"}
  - train: {name: rgb, data: smooth, preset: "${preset}", obs: [rgb], seed: "${seed}", train: {steps: "${train_steps}"}}
  - train: {name: seg, data: smooth, preset: "${preset}", obs: [seg], seed: "${seed}", train: {steps: "${train_steps}"}}
  - eval: {name: k10, checkpoints: [rgb, seg], steps: [10], names: [RGB-K10, segmentation-K10],
           episodes: "${episodes}", workers: "${workers}"}
  - report: {name: report, results: [k10], title: "Table 5.1 (current defaults): RGB vs segmentation images (K = 10)"}
