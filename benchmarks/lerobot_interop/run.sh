#!/usr/bin/env bash
# dpkit -> LeRobot interop check: record a small push-cube store with a camera, export it as
# LeRobot v3 (PNG images and video), and let LeRobot 0.6.1 (its own venv) load every frame.
#   bash benchmarks/lerobot_interop/run.sh [LEROBOT_PYTHON] [WORK]
# Writes benchmarks/results/lerobot_interop.json. Needs: .venv (scripts/setup.sh) and
#   python3.12 -m venv V && V/bin/pip install "lerobot[dataset,diffusion]==0.6.1"
set -euo pipefail
cd "$(dirname "$0")/../.."
LR=${1:-/work/lerobot-venv/bin/python}
W=${2:-runs/lerobot-interop}
rm -rf "$W" && mkdir -p "$W"
. .venv/bin/activate
dpkit record --out "$W/store.zarr" --episodes 3 --obs state,rgb --seed 0
dpkit export "$W/store.zarr" --format lerobot --out "$W/png" --task "push the cube"
dpkit export "$W/store.zarr" --format lerobot --out "$W/video" --video --task "push the cube"
python benchmarks/lerobot_interop/expected.py "$W/store.zarr" "$W/expected.npz"
"$LR" benchmarks/lerobot_interop/check_export.py "$W/expected.npz" "$W/png" "$W/video" \
  --out benchmarks/results/lerobot_interop.json
