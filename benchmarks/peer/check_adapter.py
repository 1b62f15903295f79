"""The adapter gives LeRobot's own actions (run in LeRobot's venv).

    PYTHONPATH=src /work/lerobot-venv/bin/python benchmarks/peer/check_adapter.py CKPT

Two checks, with the same initial noise on both sides, 5 random observations each:
1. episode start: LeRobot's online ``select_action`` (its observation queues, pre-processor,
   ``generate_actions``, post-processor) on a fresh episode against the adapter's
   ``predict_chunk`` given the first observation twice (as dpkit pads the history): the
   action LeRobot executes first must equal the adapter's action 1 of 16;
2. two different observation steps: LeRobot's ``predict_action_chunk`` on a batch (oldest
   step first) against the adapter: LeRobot's 8 actions must equal the adapter's actions 1..8.
"""
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from lerobot_server import LeRobotDiffusion, env_state  # noqa: E402


w = LeRobotDiffusion(Path(sys.argv[1]), steps=10)
rng = np.random.default_rng(0)
worst = {"start": 0.0, "history": 0.0}
for trial in range(5):
    ee = rng.uniform([0.3, -0.2], [0.5, 0.2], (1, 2, 2)).astype(np.float32)
    cube = rng.uniform([0.3, -0.2, -0.5], [0.5, 0.2, 0.5], (1, 2, 3)).astype(np.float32)
    noise = torch.randn((1, 16, 2), generator=torch.Generator().manual_seed(trial))
    # 1. episode start
    first = {"ee_pos": np.repeat(ee[:, :1], 2, 1), "cube_pose": np.repeat(cube[:, :1], 2, 1)}
    ours = w.predict_chunk(first, steps=10, generators=[torch.Generator().manual_seed(trial)])
    w.policy.reset()
    batch = w.pre({"observation.state": torch.from_numpy(ee[:, 0]),
                   "observation.environment_state": torch.from_numpy(env_state(cube[:, 0]))})
    theirs = w.post(w.policy.select_action(batch, noise=noise)).numpy()
    worst["start"] = max(worst["start"], float(np.abs(theirs[0] - ours[0, 1]).max()))
    # 2. a history of two different steps
    ours = w.predict_chunk({"ee_pos": ee, "cube_pose": cube}, steps=10,
                           generators=[torch.Generator().manual_seed(trial)])
    w.policy.reset()
    batch = w.pre({"observation.state": torch.from_numpy(ee),
                   "observation.environment_state": torch.from_numpy(env_state(cube))})
    theirs = w.post(w.policy.predict_action_chunk(batch, noise=noise)).numpy()
    worst["history"] = max(worst["history"], float(np.abs(theirs[0] - ours[0, 1:9]).max()))
print("max |LeRobot - adapter|:", {k: f"{v:.1e}" for k, v in worst.items()})
sys.exit(0 if max(worst.values()) < 1e-5 else 1)
