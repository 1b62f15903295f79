"""A dpkit store as the LeRobot dataset a LeRobot user would train on (dpkit venv).

    python benchmarks/peer/export_store.py STORE.zarr OUT_DIR [--checkpoint CKPT] [--rgb]
    python benchmarks/peer/export_store.py GYM.zarr OUT_DIR --state KEY[,KEY] --env-state KEY[,KEY]

The features are the ones dpkit's tiny state policy sees, under LeRobot's names:
``observation.state`` = the EE position (2), ``observation.environment_state`` = the cube's
x, y, sin 4 yaw, cos 4 yaw (dpkit.policy.features), ``action`` = the store's action (the
checkpoint's ``action_key``; default ``action``). A ``dpkit record-gym`` store has no push-cube
keys: ``--state`` and ``--env-state`` name the store keys whose concatenation (in that order) is
``observation.state`` and ``observation.environment_state`` (LeRobot's state-only DiffusionPolicy
wants both). Written with dpkit's own LeRobot v3 writer.
With ``--rgb`` (push-cube store recorded with RGB images) the features are those of dpkit's image
policy instead: ``observation.state`` = the EE position and ``observation.image`` = the store's
``rgb`` frames (H x W x 3 uint8, PNG in the parquet files; LeRobot's DiffusionPolicy crops them
to 84 x 84 as dpkit does), no environment state.
``OUT_DIR/meta/peer.json`` keeps what the policy server must tell ``dpkit eval`` (env config,
action mode, observation groups) and which store keys feed which feature.
"""

import argparse
import json
from functools import partial
from pathlib import Path

import numpy as np

from dpkit.data.lerobot_v3_writer import V3Writer
from dpkit.data.store import EpisodeStore
from dpkit.policy.features import lowdim_feature


def _cat(ep: dict, keys: list[str]) -> np.ndarray:
    """The named per-step arrays of an episode side by side, as float32 (T, D)."""
    return np.concatenate([np.asarray(ep[k], np.float32).reshape(len(ep[k]), -1) for k in keys], -1)


def export_gym(store: EpisodeStore, out: Path, state: list[str], env_keys: list[str]) -> dict:
    """A ``dpkit record-gym`` store: the named keys as LeRobot's two state features."""
    if not state or not env_keys:
        raise SystemExit("error: a gym store needs --state and --env-state (its keys: "
                         + ", ".join(store.attrs["observation_keys"]["lowdim"]) + ")")
    action_key = store.attrs.get("action_key", "action")
    keys = state + env_keys + [action_key]
    first = store.episode(0, keys)
    features = {"observation.state": ("float32", (_cat(first, state).shape[1],)),
                "observation.environment_state": ("float32", (_cat(first, env_keys).shape[1],)),
                "action": ("float32", (first[action_key].shape[1],))}
    env_id = store.attrs["gym"]["env_id"]
    writer = V3Writer(out, float(store.attrs["fps"]), features, robot_type=env_id)
    for i in range(store.n_episodes):
        ep = store.episode(i, keys)
        writer.add_episode({"observation.state": _cat(ep, state), "observation.environment_state": _cat(ep, env_keys),
                            "action": ep[action_key].astype(np.float32)}, env_id)
    writer.close()
    return {"action_key": action_key, "frames": writer.frames,
            "inputs": {"observation.state": state, "observation.environment_state": env_keys},
            "obs_shapes": {k: [_cat(first, [k]).shape[1]] for k in state + env_keys},
            "meta": {"gym": store.attrs["gym"], "policy_config": {"lowdim_inputs": state + env_keys},
                     "kind": "lerobot-diffusion"}}


def export_push_cube(store: EpisodeStore, out: Path, action_key: str, rgb: bool = False) -> dict:
    """A push-cube store: the EE position and the cube features dpkit's tiny state policy sees,
    or with ``rgb`` the EE position and the RGB camera dpkit's image policy sees."""
    if rgb and "rgb" not in store.keys:
        raise SystemExit(f"error: --rgb: {store.path} has no 'rgb' images (record with --obs state,rgb)")
    key = "rgb" if rgb else "cube_pose"          # the store key of the second feature
    first = store.episode(0, ["ee_pos", key, action_key])
    if rgb:        # the second feature: the camera, or the cube features
        name, label = "observation.image", "rgb"
        feature = ("image", tuple(int(s) for s in first["rgb"].shape[1:]))
        convert = partial(np.asarray, dtype=np.uint8)
    else:
        name, label = "observation.environment_state", "cube_pose (x, y, sin 4 yaw, cos 4 yaw)"
        feature = ("float32", (4,))
        convert = partial(lowdim_feature, "cube_pose")
    features = {"observation.state": ("float32", (first["ee_pos"].shape[1],)), name: feature,
                "action": ("float32", (first[action_key].shape[1],))}
    writer = V3Writer(out, float(store.attrs["env_config"]["control_hz"]), features,
                      robot_type="franka_panda_pybullet")
    for i in range(store.n_episodes):
        ep = store.episode(i, ["ee_pos", key, action_key])
        writer.add_episode({"observation.state": ep["ee_pos"].astype(np.float32), name: convert(ep[key]),
                            "action": ep[action_key].astype(np.float32)}, "push the cube to the target")
    writer.close()
    peer = {"action_key": action_key, "frames": writer.frames, "inputs": {"observation.state": "ee_pos", name: label},
            "meta": {"env_config": store.attrs["env_config"], "action_mode": store.attrs.get("action_mode"),
                     "policy_config": {"obs": ["rgb" if rgb else "state"]}, "kind": "lerobot-diffusion"}}
    if rgb:
        peer["image_shapes"] = {"rgb": list(feature[1])}
    return peer


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("store")
    ap.add_argument("out", type=Path)
    ap.add_argument("--checkpoint", default="")
    ap.add_argument("--state", default="", help="gym store: keys of observation.state (comma-separated)")
    ap.add_argument("--env-state", default="", help="gym store: keys of observation.environment_state")
    ap.add_argument("--rgb", action="store_true",
                    help="push-cube store: EE position + RGB camera (dpkit's image policy)")
    args = ap.parse_args()
    store = EpisodeStore.open(args.store)
    if "gym" in store.attrs:
        peer = export_gym(store, args.out, [k for k in args.state.split(",") if k],
                          [k for k in args.env_state.split(",") if k])
    else:
        action_key = "action"
        if args.checkpoint:
            ckpt = Path(args.checkpoint)
            ckpt = ckpt / "policy" if (ckpt / "policy").is_dir() else ckpt
            action_key = json.loads((ckpt / "policy.json").read_text())["policy_config"].get("action_key", "action")
        peer = export_push_cube(store, args.out, action_key, args.rgb)
    frames = peer.pop("frames")
    (args.out / "meta" / "peer.json").write_text(json.dumps({"store": str(args.store), **peer}, indent=1))
    print(f"wrote {args.out}: {store.n_episodes} episodes, {frames} frames, action '{peer['action_key']}'")


if __name__ == "__main__":
    main()
