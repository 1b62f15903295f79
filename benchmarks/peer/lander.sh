#!/usr/bin/env bash
# dpkit's default recipe against LeRobot 0.6.1's DiffusionPolicy on a second store (issue 33):
# Gymnasium's continuous Lunar Lander (benchmarks/peer/lunar_lander.py), 100 demonstrations of
# Gymnasium's heuristic recorded with `dpkit record-gym`, 3 training seeds per side, each policy
# on the same 500 seeded episodes (seed 1000) at K = 10. Skips what is done. Run from the repo
# root in dpkit's venv, nothing else running (the trainings are timed); LeRobot's venv at
# LEROBOT_BIN (default /work/lerobot-venv/bin; it needs lerobot[diffusion,dataset,training]==0.6.1
# and pyzmq). About 2 h here: dpkit trains in ~4.5 min per seed, LeRobot in ~18 min.
#   bash benchmarks/peer/lander.sh [RUNS_DIR]
set -euo pipefail
R=${1:-runs/peer-lander}
export PYTHONPATH="$PWD/src:$PWD/benchmarks/peer${PYTHONPATH:+:$PYTHONPATH}"
mkdir -p "$R"
[ -d "$R/lander.zarr" ] || dpkit record-gym --env-id DpkitPeer/LunarLanderContinuous-v3 --env-module lunar_lander \
  --expert lunar_lander:expert --episodes 100 --seed 0 --gym.obs.lander "[0:6]" --gym.obs.legs "[6:8]" \
  --out "$R/lander.zarr"
for s in 0 1 2; do
  [ -f "$R/dp-s$s/policy/policy.json" ] || dpkit train --data "$R/lander.zarr" --obs state --seed "$s" \
    --train.threads 2 --progress false --out "$R/dp-s$s"
  [ -f "$R/ev-dp-s$s/summary.json" ] || dpkit eval "$R/dp-s$s/policy" --out "$R/ev-dp-s$s" --episodes 500 \
    --seed 1000 --steps 10 --workers 2 --progress false --plots false --names "dp-s$s"
done
python benchmarks/peer_lerobot.py run "$R/lander.zarr" "$R" --episodes 500 --state lander --env-state legs
python benchmarks/peer_lerobot.py table "$R" --dpkit "$R" --dpkit-variant dp \
  --store-name "Gymnasium LunarLanderContinuous-v3, 100 demos of its heuristic ($R/lander.zarr)" \
  --out benchmarks/results/peer_lerobot_lander.json
python benchmarks/peer/latency.py "$R/dp-s0/policy" "$R/lr-s0" "$R/lander-lerobot" \
  --out benchmarks/results/peer_latency_lander.json
