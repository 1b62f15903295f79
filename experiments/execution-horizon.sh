#!/bin/bash
# Issue 27: the execution horizon (actions executed per chunk before re-planning), chosen by
# measurement. No training: the three default-recipe trainings of experiments/defaults-ablation.sh
# (rel-x0, seeds 0-2) are evaluated with --action_steps 2, 4, 12 beside their default 8, on the
# same 200 seeded episodes (seed 1000).
#   bash experiments/execution-horizon.sh [RUNS_DIR]
#   python benchmarks/defaults_ablation.py RUNS_DIR --baseline rel-x0 --only 'rel-x0(-a[0-9]+)?' \
#     --what "issue 27: execution horizon" --out benchmarks/results/execution_horizon.json
set -euo pipefail
R=${1:-runs/i27}
for s in 0 1 2; do
  for a in ${HORIZONS:-4 2 12}; do
    [ -f "$R/ev-rel-x0-a$a-s$s/summary.json" ] || dpkit eval "$R/rel-x0-s$s" --steps 10 --action_steps "$a" \
      --episodes 200 --seed 1000 --workers 2 --progress false --plots false --names "rel-x0-a$a-s$s" \
      --out "$R/ev-rel-x0-a$a-s$s"
  done
done
