#!/usr/bin/env bash
# Serve a LeRobot run (benchmarks/peer/lerobot_server.py) and evaluate it with dpkit eval --remote
# on the seeded episodes dpkit's own policies were evaluated on.
#   bash benchmarks/peer/eval_lerobot.sh RUN_DIR DATASET_DIR OUT_DIR [EPISODES] [SEED] [PORT]
set -euo pipefail
RUN=$1; DATA=$2; OUT=$3; EPISODES=${4:-200}; SEED=${5:-1000}; PORT=${6:-5561}
LR=${LEROBOT_PYTHON:-/work/lerobot-venv/bin/python}
PYTHONPATH=src "$LR" benchmarks/peer/lerobot_server.py "$RUN/checkpoints/last/pretrained_model" \
  --dataset "$DATA" --port "$PORT" --threads 1 > "$OUT.server.log" 2>&1 &
SERVER=$!
trap 'kill $SERVER 2>/dev/null || true' EXIT
for _ in $(seq 120); do grep -q "serving" "$OUT.server.log" 2>/dev/null && break; sleep 0.5; done
dpkit eval --remote "127.0.0.1:$PORT" --steps 10 --episodes "$EPISODES" --seed "$SEED" --workers 2 \
  --progress false --plots false --names "$(basename "$RUN")" --out "$OUT"
