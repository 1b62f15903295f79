"""Write the tiny LeRobotDataset v3 that dpkit's tests read (run in LeRobot 0.6.1's own venv).

    /work/lerobot-venv/bin/python benchmarks/lerobot_interop/make_fixture.py tests/data/lerobot_v3_tiny

LeRobot itself writes the folder: 3 episodes (5, 6, 7 frames) at 10 fps, two tasks, a state,
an environment state, an action, one camera as video (AV1, LeRobot's default codec) and one
as PNG images. Beside it, ``expected.npz`` holds the arrays that went in and the frames that
LeRobotDataset decodes back, so dpkit's reader is checked against LeRobot's own decoding.
"""

import os
import shutil
import sys
from pathlib import Path

import numpy as np

os.environ["HF_HUB_OFFLINE"] = "1"
from lerobot.datasets.lerobot_dataset import LeRobotDataset  # noqa: E402

out = Path(sys.argv[1])
if out.exists():
    shutil.rmtree(out)
H = W = 32
features = {
    "observation.state": {"dtype": "float32", "shape": (4,), "names": None},
    "observation.environment_state": {"dtype": "float32", "shape": (3,), "names": None},
    "observation.images.top": {"dtype": "video", "shape": (H, W, 3), "names": ["height", "width", "channels"]},
    "observation.images.wrist": {"dtype": "image", "shape": (H, W, 3), "names": ["height", "width", "channels"]},
    "action": {"dtype": "float32", "shape": (2,), "names": None},
}
ds = LeRobotDataset.create("local/lerobot_v3_tiny", fps=10, features=features, root=out, use_videos=True)
rng = np.random.default_rng(0)
yy, xx = np.mgrid[0:H, 0:W]
expected = {}
for e, length in enumerate((5, 6, 7)):
    state = rng.normal(size=(length, 4)).astype(np.float32)
    env = rng.normal(size=(length, 3)).astype(np.float32)
    action = rng.normal(size=(length, 2)).astype(np.float32)
    # smooth pictures (a moving blob on a gradient): video coding keeps them close
    top = np.zeros((length, H, W, 3), np.uint8)
    wrist = np.zeros((length, H, W, 3), np.uint8)
    for t in range(length):
        cx, cy = 8 + 3 * t, 10 + 2 * e
        blob = np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / 30.0)
        top[t, ..., 0] = (60 + 150 * blob).astype(np.uint8)
        top[t, ..., 1] = (4 * xx + 20 * e).astype(np.uint8)
        top[t, ..., 2] = (4 * yy).astype(np.uint8)
        wrist[t] = rng.integers(0, 256, size=(H, W, 3), dtype=np.uint8)     # PNG is lossless
    for t in range(length):
        ds.add_frame({"observation.state": state[t], "observation.environment_state": env[t],
                      "action": action[t], "observation.images.top": top[t],
                      "observation.images.wrist": wrist[t], "task": ["push the cube", "reach"][e % 2]})
    ds.save_episode()
    for name, arr in (("state", state), ("env", env), ("action", action), ("top", top), ("wrist", wrist)):
        expected[f"{name}_{e}"] = arr
ds.finalize()

back = LeRobotDataset("local/lerobot_v3_tiny", root=out)
for e in range(3):
    lo = int(back.meta.episodes["dataset_from_index"][e])
    hi = int(back.meta.episodes["dataset_to_index"][e])
    frames = [back[i]["observation.images.top"].numpy() for i in range(lo, hi)]     # C,H,W float in [0,1]
    expected[f"top_decoded_{e}"] = np.stack([np.round(np.moveaxis(f, 0, -1) * 255).astype(np.uint8) for f in frames])
np.savez_compressed(out.parent / f"{out.name}.expected.npz", **expected)
print("wrote", out, "and", out.parent / f"{out.name}.expected.npz")
