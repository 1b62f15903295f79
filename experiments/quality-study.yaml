# Do the data-quality scores predict a policy's success? (issue 31, item 4)
# Ten stores of one task -- the two experts, thinned (30 demonstrations), filtered (the 30 %
# least smooth dropped), one with a hole in its starts (dpkit filter --drop-start-box), and
# shaky, teleop-like recordings (--jitter: Gaussian noise on every commanded EE target) -- are
# scored; one policy is trained on each, on dpkit's default recipe at the quickstart's budget
# (tiny state U-Net, 3000 steps), and all are evaluated on the same seeded episodes at K = 10.
#   dpkit experiment experiments/quality-study.yaml --size small --out runs/quality-study-small --publish benchmarks/results
#   dpkit experiment experiments/quality-study.yaml --size small --set seed=1 --out runs/quality-study-small-seed1 --publish benchmarks/results
#   python benchmarks/quality_vs_success.py benchmarks/results/quality-study-small*.json
# (the demonstrations are the same for every training seed; the last command gives the rank
# correlations, their intervals and the scatter figure of docs/data-quality.md)
name: quality-study
sizes:
  small: {seed: 0, demos: 100, few: 30, preset: tiny, train_steps: 3000, episodes: 200, workers: 2}
  full:  {seed: 0, demos: 200, few: 60, preset: tiny, train_steps: 15000, episodes: 500, workers: 8}
steps:
  - record: {name: smooth, expert: smooth, episodes: "${demos}", seed: 0, workers: "${workers}"}
  - record: {name: grid, expert: grid, episodes: "${demos}", seed: 0, workers: "${workers}"}
  - record: {name: smooth-few, expert: smooth, episodes: "${few}", seed: 0, workers: "${workers}"}
  - record: {name: grid-few, expert: grid, episodes: "${few}", seed: 0, workers: "${workers}"}
  - filter: {name: smooth-best, data: smooth, drop_worst: 30%, by: smoothness}
  - filter: {name: grid-best, data: grid, drop_worst: 30%, by: smoothness}
  - filter: {name: smooth-hole, data: smooth, drop_start_box: [0.28, 0.40, 0.10, 0.35]}
  - record: {name: smooth-shaky2, expert: smooth, jitter: 0.002, episodes: "${demos}", seed: 0, workers: "${workers}"}
  - record: {name: smooth-shaky5, expert: smooth, jitter: 0.005, episodes: "${demos}", seed: 0, workers: "${workers}"}
  - record: {name: grid-shaky3, expert: grid, jitter: 0.003, episodes: "${demos}", seed: 0, workers: "${workers}"}
  - score:
      name: scores
      data: [smooth, grid, smooth-few, grid-few, smooth-best, grid-best, smooth-hole, smooth-shaky2, smooth-shaky5,
             grid-shaky3]
      names: [smooth, grid, smooth-few, grid-few, smooth-best, grid-best, smooth-hole, smooth-shaky2, smooth-shaky5,
              grid-shaky3]
  - train: {name: p-smooth, data: smooth, preset: "${preset}", obs: [state], seed: "${seed}", train: {steps: "${train_steps}"}}
  - train: {name: p-grid, data: grid, preset: "${preset}", obs: [state], seed: "${seed}", train: {steps: "${train_steps}"}}
  - train: {name: p-smooth-few, data: smooth-few, preset: "${preset}", obs: [state], seed: "${seed}",
            train: {steps: "${train_steps}"}}
  - train: {name: p-grid-few, data: grid-few, preset: "${preset}", obs: [state], seed: "${seed}",
            train: {steps: "${train_steps}"}}
  - train: {name: p-smooth-best, data: smooth-best, preset: "${preset}", obs: [state], seed: "${seed}",
            train: {steps: "${train_steps}"}}
  - train: {name: p-grid-best, data: grid-best, preset: "${preset}", obs: [state], seed: "${seed}",
            train: {steps: "${train_steps}"}}
  - train: {name: p-smooth-hole, data: smooth-hole, preset: "${preset}", obs: [state], seed: "${seed}",
            train: {steps: "${train_steps}"}}
  - train: {name: p-smooth-shaky2, data: smooth-shaky2, preset: "${preset}", obs: [state], seed: "${seed}",
            train: {steps: "${train_steps}"}}
  - train: {name: p-smooth-shaky5, data: smooth-shaky5, preset: "${preset}", obs: [state], seed: "${seed}",
            train: {steps: "${train_steps}"}}
  - train: {name: p-grid-shaky3, data: grid-shaky3, preset: "${preset}", obs: [state], seed: "${seed}",
            train: {steps: "${train_steps}"}}
  - eval:
      name: k10
      checkpoints: [p-smooth, p-grid, p-smooth-few, p-grid-few, p-smooth-best, p-grid-best, p-smooth-hole,
                    p-smooth-shaky2, p-smooth-shaky5, p-grid-shaky3]
      names: [smooth, grid, smooth-few, grid-few, smooth-best, grid-best, smooth-hole, smooth-shaky2, smooth-shaky5,
              grid-shaky3]
      steps: [10]
      episodes: "${episodes}"
      workers: "${workers}"
  - report: {name: report, results: [k10], scores: [scores],
             title: "Do the data-quality scores predict success? (K = 10, one policy per store)"}
