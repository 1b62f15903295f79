#!/bin/bash
# Issue 27: one-seed screen of further recipe choices against the default (rel-x0 of
# experiments/defaults-ablation.sh: same store, same flags, same 200 seeded episodes). A variant
# that wins here earns 3 training seeds before it may become a default.
#   bash experiments/defaults-screen.sh [RUNS_DIR] [VARIANT ...]      (~8 min per variant here)
#   SEEDS="1 2" bash experiments/defaults-screen.sh runs/i27 lr1e3     (more training seeds of a variant)
#   python benchmarks/defaults_ablation.py RUNS_DIR --baseline rel-x0 --only 'rel-x0(-(lr1e3|noema|warm100))?' \
#     --what "issue 27: one-seed screen" --out benchmarks/results/defaults_screen.json
set -euo pipefail
R=${1:-runs/i27}
shift || true
. "$(dirname "$0")/lib.sh"
declare -A FLAGS=(
  [lr1e3]="--train.lr 1e-3"             # twice the tiny preset's 5e-4
  [noema]="--train.ema_max 0"           # EMA decay 0: the raw weights
  [warm100]="--train.warmup_steps 100"  # a fifth of the 500 warm-up steps
)
VARIANTS=("$@")
[ ${#VARIANTS[@]} -gt 0 ] || VARIANTS=(lr1e3 noema)
for v in "${VARIANTS[@]}"; do
  name="rel-x0-$v"
  for s in ${SEEDS:-0}; do
    train_run "$R/$name-s$s" --data "$R/demos100.zarr" --preset tiny --obs state \
      --seed "$s" --train.steps 3000 --train.threads 2 --progress false --policy.action_key action \
      --policy.diffusion.prediction_type sample ${FLAGS[$v]}
    [ -f "$R/ev-$name-s$s/summary.json" ] || dpkit eval "$R/$name-s$s" --steps 10 --episodes 200 --seed 1000 \
      --workers 2 --progress false --plots false --names "$name-s$s" --out "$R/ev-$name-s$s"
  done
done
