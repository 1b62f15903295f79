#!/usr/bin/env bash
# Train LeRobot 0.6.1's DiffusionPolicy on a LeRobot dataset, at dpkit's tiny size and recipe
# budget (issue 33): horizon 16, 2 observation steps, 8 action steps, U-Net (32, 64, 128),
# kernel 5, 8 groups, step embedding 64; the steps and batch of dpkit's default (3000 x 64).
# Everything else is LeRobot's own default (epsilon prediction, DDPM training with 100 steps,
# Adam lr 1e-4, cosine schedule with 500 warm-up steps, no EMA). DDIM with 10 steps for
# inference is set at serve time (benchmarks/peer/lerobot_server.py --steps).
# An image dataset (export_store.py --rgb) also gets Chi et al.'s (and dpkit's) image encoder set-up:
# ResNet-18 trained from scratch with group norm, random 84 x 84 crops. LeRobot 0.6.1's own default,
# ImageNet weights with batch norm and no crop, downloads the weights at start: impossible here (no
# internet), and not the recipe dpkit's policy is compared on.
#   bash benchmarks/peer/train_lerobot.sh DATASET_DIR OUT_DIR SEED [LEROBOT_BIN_DIR]
# EXTRA="--policy.prediction_type=sample --policy.optimizer_lr=5e-4" adds flags (a variant).
# LeRobot's venv: python3.12 -m venv V && V/bin/pip install "lerobot[diffusion,dataset,training]==0.6.1" pyzmq
set -euo pipefail
DATA=$1; OUT=$2; SEED=$3; BIN=${4:-/work/lerobot-venv/bin}
STEPS=${STEPS:-3000}; BATCH=${BATCH:-64}; WORKERS=${WORKERS:-2}
export HF_HUB_OFFLINE=1
mkdir -p "$(dirname "$OUT")"
IMAGE=()
if grep -q '"image_shapes"' "$DATA/meta/peer.json" 2>/dev/null; then
  IMAGE=(--policy.pretrained_backbone_weights=null --policy.use_group_norm=true '--policy.crop_shape=[84,84]')
fi
start=$(date +%s.%N)
"$BIN/lerobot-train" --dataset.repo_id="local/$(basename "$DATA")" --dataset.root="$DATA" \
  --policy.type=diffusion --policy.device=cpu --policy.push_to_hub=false \
  --policy.n_obs_steps=2 --policy.horizon=16 --policy.n_action_steps=8 \
  '--policy.down_dims=[32,64,128]' --policy.kernel_size=5 --policy.n_groups=8 \
  --policy.diffusion_step_embed_dim=64 \
  --steps="$STEPS" --batch_size="$BATCH" --num_workers="$WORKERS" --log_freq=100 --save_freq="$STEPS" \
  --wandb.enable=false --seed="$SEED" --output_dir="$OUT" "${IMAGE[@]}" ${EXTRA:-} > "$OUT.log" 2>&1
end=$(date +%s.%N)
IMAGE_FLAGS="${IMAGE[*]}" python3 - "$OUT" "$start" "$end" "$STEPS" "$BATCH" "$SEED" "$WORKERS" <<'PY'
import json, os, sys
out, start, end, steps, batch, seed, workers = sys.argv[1:]
wall = float(end) - float(start)
json.dump({"extra_flags": os.environ.get("EXTRA", ""), "image_flags": os.environ.get("IMAGE_FLAGS", ""), "wall_s": wall, "steps": int(steps), "batch": int(batch), "seed": int(seed),
           "dataloader_workers": int(workers), "samples_per_s": int(steps) * int(batch) / wall},
          open(f"{out}/train_time.json", "w"), indent=1)
print(f"{out}: {wall:.0f} s, {int(steps) * int(batch) / wall:.0f} samples/s")
PY
