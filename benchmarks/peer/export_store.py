"""A dpkit push-cube store as the LeRobot dataset a LeRobot user would train on (dpkit venv).

    python benchmarks/peer/export_store.py STORE.zarr OUT_DIR [--checkpoint CKPT]

The features are the ones dpkit's tiny state policy sees, under LeRobot's names:
``observation.state`` = the EE position (2), ``observation.environment_state`` = the cube's
x, y, sin 4 yaw, cos 4 yaw (dpkit.policy.features), ``action`` = the store's action (the
checkpoint's ``action_key``; default ``action``). Written with dpkit's own LeRobot v3 writer.
``OUT_DIR/meta/peer.json`` keeps what the policy server must tell ``dpkit eval`` (env config,
action mode, observation groups) and which store keys feed which feature.
"""

import argparse
import json
from pathlib import Path

import numpy as np

from dpkit.data.lerobot_v3_writer import V3Writer
from dpkit.data.store import EpisodeStore
from dpkit.policy.features import lowdim_feature

ap = argparse.ArgumentParser()
ap.add_argument("store")
ap.add_argument("out", type=Path)
ap.add_argument("--checkpoint", default="")
args = ap.parse_args()
store = EpisodeStore.open(args.store)
action_key = "action"
if args.checkpoint:
    ckpt = Path(args.checkpoint) / "policy" if (Path(args.checkpoint) / "policy").is_dir() else Path(args.checkpoint)
    meta = json.loads((ckpt / "policy.json").read_text())
    action_key = meta["policy_config"].get("action_key", "action")
fps = float(store.attrs["env_config"]["control_hz"])
first = store.episode(0, ["ee_pos", "cube_pose", action_key])
features = {"observation.state": ("float32", (first["ee_pos"].shape[1],)),
            "observation.environment_state": ("float32", (4,)),
            "action": ("float32", (first[action_key].shape[1],))}
writer = V3Writer(args.out, fps, features, robot_type="franka_panda_pybullet")
for i in range(store.n_episodes):
    ep = store.episode(i, ["ee_pos", "cube_pose", action_key])
    writer.add_episode({"observation.state": ep["ee_pos"].astype(np.float32),
                        "observation.environment_state": lowdim_feature("cube_pose", ep["cube_pose"]),
                        "action": ep[action_key].astype(np.float32)}, "push the cube to the target")
writer.close()
peer = {"store": str(args.store), "action_key": action_key,
        "inputs": {"observation.state": "ee_pos",
                   "observation.environment_state": "cube_pose (x, y, sin 4 yaw, cos 4 yaw)"},
        "meta": {"env_config": store.attrs["env_config"], "action_mode": store.attrs.get("action_mode"),
                 "policy_config": {"obs": ["state"]}, "kind": "lerobot-diffusion"}}
(args.out / "meta" / "peer.json").write_text(json.dumps(peer, indent=1))
print(f"wrote {args.out}: {store.n_episodes} episodes, {writer.frames} frames, action '{action_key}'")
