"""Load folders that ``dpkit export --format lerobot`` wrote with LeRobot 0.6.1 itself (its own venv).

    /work/lerobot-venv/bin/python benchmarks/lerobot_interop/check_export.py EXPECTED.npz DIR [DIR ...] --out R.json

EXPECTED.npz holds the store's arrays by LeRobot name and episode (``NAME|E``). For every
folder: LeRobotDataset opens it offline, every frame of every feature is compared (exact
for vectors and PNG images, mean absolute difference for video), and a training-style
request with ``delta_timestamps`` (2 observation steps, 16 action steps, as a diffusion policy
asks) is served. The findings go to R.json; the exit code is 1 if any check failed.
"""

import argparse
import json
import os
import platform
import sys
from pathlib import Path

import numpy as np

os.environ["HF_HUB_OFFLINE"] = "1"
import lerobot  # noqa: E402
from lerobot.datasets.lerobot_dataset import LeRobotDataset  # noqa: E402

p = argparse.ArgumentParser()
p.add_argument("expected")
p.add_argument("folders", nargs="+")
p.add_argument("--out", required=True)
args = p.parse_args()
expected = np.load(args.expected)
report = {"lerobot": lerobot.__version__, "python": platform.python_version(), "folders": {}}
ok = True
for folder in map(Path, args.folders):
    ds = LeRobotDataset(f"local/{folder.name}", root=folder)
    meta = ds.meta
    checks = {"episodes": meta.total_episodes, "frames": meta.total_frames, "fps": meta.fps,
              "codebase_version": meta.info["codebase_version"], "features": {}}
    for e in range(meta.total_episodes):
        lo, hi = int(meta.episodes["dataset_from_index"][e]), int(meta.episodes["dataset_to_index"][e])
        items = [ds[i] for i in range(lo, hi)]
        for name, feat in meta.features.items():
            key = f"{name}|{e}"
            if key not in expected:
                continue
            want = expected[key]
            if feat["dtype"] in ("image", "video"):     # LeRobot gives C x H x W floats in [0, 1]
                got = np.stack([np.round(np.moveaxis(it[name].numpy(), 0, -1) * 255) for it in items])
                diff = float(np.abs(got - want.astype(np.float64)).mean())
                good = diff == 0.0 if feat["dtype"] == "image" else diff < 4.0
            else:
                got = np.stack([it[name].numpy().reshape(-1) for it in items])
                diff = float(np.abs(got - want.reshape(len(want), -1)).max())
                good = diff == 0.0
            c = checks["features"].setdefault(name, {"dtype": feat["dtype"], "max_episode_diff": 0.0, "ok": True})
            c["max_episode_diff"] = max(c["max_episode_diff"], diff)
            c["ok"] = c["ok"] and good
            ok = ok and good
        tasks = [it["task"] for it in items]
        checks.setdefault("tasks", []).append(sorted(set(tasks)))
    dt = 1.0 / meta.fps
    cams = [k for k, f in meta.features.items() if f["dtype"] in ("image", "video")]
    obs = [k for k in meta.features if k.startswith("observation.")]
    deltas = {k: [-dt, 0.0] for k in obs} | {"action": [i * dt for i in range(-1, 15)]}
    windowed = LeRobotDataset(f"local/{folder.name}", root=folder, delta_timestamps=deltas)
    item = windowed[len(windowed) // 2]
    checks["delta_timestamps"] = {k: list(item[k].shape) for k in deltas}
    checks["stats_keys"] = sorted(meta.stats)
    report["folders"][folder.name] = checks
report["ok"] = ok
Path(args.out).write_text(json.dumps(report, indent=1))
print(json.dumps(report, indent=1))
sys.exit(0 if ok else 1)
