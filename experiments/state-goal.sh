#!/bin/bash
# Issue 27's state goal on the default recipe: 199 smooth demonstrations (recorded in the
# default ee_rel mode), the tiny state policy with every default (relative EE actions, x0
# prediction, lr 1e-3), 15 000 steps, 3 training seeds, each evaluated at K = 10 on the same
# 500 seeded episodes (seed 1000). Trainings and evaluations run one after another, alone.
#   bash experiments/state-goal.sh [RUNS_DIR]       (~25 min per training + evaluation here)
#   python benchmarks/defaults_ablation.py RUNS_DIR --baseline goal15k --only 'goal15k' \
#     --what "issue 27: state goal" --out benchmarks/results/state_goal.json
set -euo pipefail
R=${1:-runs/goal}
mkdir -p "$R"
T() { /usr/bin/time -f "%e s $*" -a -o "$R/times.txt" "$@"; }
[ -d "$R/demos199.zarr" ] || T dpkit record --out "$R/demos199.zarr" --expert smooth --episodes 199 --seed 0 --workers 2 --progress false
for s in ${SEEDS:-0 1 2}; do
  [ -f "$R/goal15k-s$s/policy/policy.json" ] || T dpkit train --data "$R/demos199.zarr" --obs state --seed "$s" \
    --train.steps 15000 --train.threads 2 --progress false --out "$R/goal15k-s$s"
  [ -f "$R/ev-goal15k-s$s/summary.json" ] || T dpkit eval "$R/goal15k-s$s" --steps 10 --episodes 500 --seed 1000 \
    --workers 2 --progress false --plots false --names "goal15k-s$s" --out "$R/ev-goal15k-s$s"
done
