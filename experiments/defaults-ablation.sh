#!/bin/bash
# Issue 27: the default recipe chosen by measurement (docs/policy.md, "Defaults").
# Quickstart scale: 100 smooth demonstrations recorded in ee_rel mode (so one store holds the
# relative actions 'action' and the absolute targets 'ee_target'), tiny state policy, 3000
# steps, every variant evaluated at K = 10 on the same 200 seeded episodes (seed 1000, the
# quickstart's). Variants differ only in the flags below; 3 training seeds for the old default
# and the winner, 1 for the screened-out ones.
#   bash experiments/defaults-ablation.sh [RUNS_DIR]      (~10 min per training + evaluation here)
#   python benchmarks/defaults_ablation.py RUNS_DIR --out benchmarks/results/defaults_ablation.json
set -euo pipefail
R=${1:-runs/i27}
mkdir -p "$R"
. "$(dirname "$0")/lib.sh"
[ -d "$R/demos100.zarr" ] || T dpkit record --out "$R/demos100.zarr" --expert smooth --episodes 100 --seed 0 --workers 2 --env.action_mode ee_rel --progress false
train() { name=$1; seed=$2; shift 2
  train_run "$R/$name-s$seed" --data "$R/demos100.zarr" --preset tiny --obs state --seed "$seed" --train.steps 3000 --train.threads 2 --progress false "$@"
  [ -f "$R/ev-$name-s$seed/summary.json" ] || T dpkit eval "$R/$name-s$seed" --steps 10 --episodes 200 --seed 1000 --workers 2 --progress false --plots false --names "$name-s$seed" --out "$R/ev-$name-s$seed"
}
ABS="--policy.action_key ee_target --policy.diffusion.prediction_type epsilon"
REL="--policy.action_key action"
# screen (seed 0)
train abs-eps 0 $ABS
train rel-eps 0 $REL --policy.diffusion.prediction_type epsilon
train rel-x0 0 $REL --policy.diffusion.prediction_type sample
train abs-x0 0 --policy.action_key ee_target --policy.diffusion.prediction_type sample
# the old default and the winner over 3 training seeds
for s in 1 2; do
  train rel-x0 $s $REL --policy.diffusion.prediction_type sample
  train abs-eps $s $ABS
done
