"""The adapter gives LeRobot's own actions (run in LeRobot's venv).

    PYTHONPATH=src /work/lerobot-venv/bin/python benchmarks/peer/check_adapter.py CKPT

Two checks, with the same initial noise on both sides, 5 random observations each:
1. episode start: LeRobot's online ``select_action`` (its observation queues, pre-processor,
   ``generate_actions``, post-processor) on a fresh episode against the adapter's
   ``predict_chunk`` given the first observation twice (as dpkit pads the history): the
   action LeRobot executes first must equal the adapter's action 1 of 16;
2. two different observation steps: LeRobot's ``predict_action_chunk`` on a batch (oldest
   step first) against the adapter: LeRobot's 8 actions must equal the adapter's actions 1..8.
A policy trained on an image dataset (``export_store.py --rgb``) gets random camera frames
(uint8, as ``dpkit eval`` sends them; LeRobot's side the same frames as floats in [0, 1]) in
place of the cube pose.
"""
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from lerobot_server import LeRobotDiffusion, env_state  # noqa: E402


w = LeRobotDiffusion(Path(sys.argv[1]), steps=10)
image = w.policy.config.image_features
hw = tuple(next(iter(image.values())).shape[1:]) if image else ()
rng = np.random.default_rng(0)
worst = {"start": 0.0, "history": 0.0}


def lerobot_batch(ee, second, steps):
    """LeRobot's own inputs for steps ``steps`` of the observation (before its pre-processor)."""
    batch = {"observation.state": torch.from_numpy(ee[:, steps])}
    if image:
        batch["observation.image"] = torch.from_numpy(second[:, steps]).permute(
            *range(second[:, steps].ndim - 3), -1, -3, -2).float() / 255.0
    else:
        batch["observation.environment_state"] = torch.from_numpy(env_state(second[:, steps]))
    return w.pre(batch)


for trial in range(5):
    ee = rng.uniform([0.3, -0.2], [0.5, 0.2], (1, 2, 2)).astype(np.float32)
    if image:
        second, key = rng.integers(0, 256, (1, 2, *hw, 3), dtype=np.uint8), "rgb"
    else:
        second, key = rng.uniform([0.3, -0.2, -0.5], [0.5, 0.2, 0.5], (1, 2, 3)).astype(np.float32), "cube_pose"
    noise = torch.randn((1, 16, 2), generator=torch.Generator().manual_seed(trial))
    # 1. episode start
    first = {"ee_pos": np.repeat(ee[:, :1], 2, 1), key: np.repeat(second[:, :1], 2, 1)}
    ours = w.predict_chunk(first, steps=10, generators=[torch.Generator().manual_seed(trial)])
    w.policy.reset()
    theirs = w.post(w.policy.select_action(lerobot_batch(ee, second, 0), noise=noise)).numpy()
    worst["start"] = max(worst["start"], float(np.abs(theirs[0] - ours[0, 1]).max()))
    # 2. a history of two different steps
    ours = w.predict_chunk({"ee_pos": ee, key: second}, steps=10, generators=[torch.Generator().manual_seed(trial)])
    w.policy.reset()
    theirs = w.post(w.policy.predict_action_chunk(lerobot_batch(ee, second, slice(None)), noise=noise)).numpy()
    worst["history"] = max(worst["history"], float(np.abs(theirs[0] - ours[0, 1:9]).max()))
print("max |LeRobot - adapter|:", {k: f"{v:.1e}" for k, v in worst.items()}, "(image policy)" if image else "")
sys.exit(0 if max(worst.values()) < 1e-5 else 1)
