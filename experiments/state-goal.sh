#!/bin/bash
# Issue 27's state goal on the default recipe: 199 smooth demonstrations (recorded in the
# default ee_rel mode), the tiny state policy with every default (relative EE actions, x0
# prediction, lr 1e-3), 15 000 steps, 3 training seeds, each evaluated at K = 10 on the same
# 500 seeded episodes (seed 1000). Trainings and evaluations run one after another, alone.
#   bash experiments/state-goal.sh [RUNS_DIR]       (~25 min per training + evaluation here)
#   NAME=obsnoise3mm TRAIN_FLAGS="--train.obs_noise 0.003" SEEDS=0 bash experiments/state-goal.sh runs/goal
#     a variant of the recipe, trained and evaluated the same way beside it (one seed here)
#   NAME=even STORE=demos199-even RECORD_FLAGS="--starts even" bash experiments/state-goal.sh runs/goal
#     a variant of the data: 199 demonstrations recorded with other flags into their own store
#   python benchmarks/defaults_ablation.py RUNS_DIR --baseline goal15k --only 'goal15k' \
#     --what "issue 27: state goal" --out benchmarks/results/state_goal.json
set -euo pipefail
R=${1:-runs/goal}
mkdir -p "$R"
. "$(dirname "$0")/lib.sh"
D="$R/${STORE:-demos199}.zarr"
# shellcheck disable=SC2086  # RECORD_FLAGS is a list of flags
[ -d "$D" ] || T dpkit record --out "$D" --expert smooth --episodes 199 --seed 0 --workers 2 --progress false ${RECORD_FLAGS:-}
N=${NAME:-goal15k}
for s in ${SEEDS:-0 1 2}; do
  # shellcheck disable=SC2086  # TRAIN_FLAGS is a list of flags
  train_run "$R/$N-s$s" --data "$D" --obs state --seed "$s" \
    --train.steps 15000 --train.threads 2 --progress false ${TRAIN_FLAGS:-}
  [ -f "$R/ev-$N-s$s/summary.json" ] || T dpkit eval "$R/$N-s$s" --steps 10 --episodes 500 --seed 1000 \
    --workers 2 --progress false --plots false --names "$N-s$s" --out "$R/ev-$N-s$s"
done
