"""Serve a LeRobot DiffusionPolicy checkpoint to ``dpkit eval --remote`` (run in LeRobot's venv).

    PYTHONPATH=src /work/lerobot-venv/bin/python benchmarks/peer/lerobot_server.py \
        RUN/checkpoints/last/pretrained_model --dataset DATASET_DIR --port 5561 [--steps 10] [--threads 2]

The adapter is dpkit's ``dpkit.serve.adapter`` (numpy + pyzmq; dpkit's ``src`` on PYTHONPATH):
this file only maps the protocol's observations to LeRobot's batch and back. A request's
``ee_pos`` (B, 2, 2) becomes ``observation.state``, its ``cube_pose`` (B, 2, 3) becomes
``observation.environment_state`` = (x, y, sin 4 yaw, cos 4 yaw), as in the dataset
(benchmarks/peer/export_store.py); for an image dataset (``export_store.py --rgb``) a request's
``rgb`` (B, 2, H, W, 3) uint8 becomes ``observation.image`` (B, 2, 3, H, W) in [0, 1], as LeRobot's
own env wrapper converts camera frames, and ``ee_pos`` ``observation.state``; for a ``dpkit record-gym`` store the dataset's
``meta/peer.json`` names the store keys of each feature, and a request's keys are concatenated
the same way. LeRobot's own pre-processor normalises them and its
post-processor un-normalises the actions; the sampling is LeRobot's
``conditional_sample`` over the whole horizon (so the reply has all 16 actions) with DDIM at
the request's number of steps (default ``--steps``), the noise drawn per row from the
request's generators.
"""

import argparse
import hashlib
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

os.environ["HF_HUB_OFFLINE"] = "1"
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "src"))

import torch  # noqa: E402
from diffusers import DDIMScheduler  # noqa: E402
from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy  # noqa: E402
from lerobot.policies.factory import make_pre_post_processors  # noqa: E402

from dpkit.policy.features import lowdim_feature  # noqa: E402
from dpkit.serve.adapter import description, serve_policy  # noqa: E402
from peer_meta import is_gym, obs_shapes, read_peer  # noqa: E402  (this folder)


def env_state(cube_pose) -> np.ndarray:
    """``observation.environment_state`` of the dataset (benchmarks/peer/export_store.py): the
    cube features dpkit's policy sees, x, y, sin 4 yaw, cos 4 yaw."""
    return lowdim_feature("cube_pose", cube_pose)


class LeRobotDiffusion:
    """A LeRobot DiffusionPolicy behind the adapter's policy interface."""

    obs_keys = ("ee_pos", "cube_pose")
    image_keys = ()

    def __init__(self, path: Path, steps: int, inputs: dict | None = None):
        self.inputs = inputs            # gym store: feature -> [store keys], else the push-cube mapping
        if inputs:
            self.obs_keys = tuple(inputs["observation.state"]) + tuple(inputs["observation.environment_state"])
        self.policy = DiffusionPolicy.from_pretrained(str(path))
        if self.policy.config.image_features and not inputs:    # an image policy: EE position + the camera
            self.image_keys = ("rgb",)
            self.obs_keys = ("ee_pos", "rgb")
        self.policy.eval()
        self.pre, self.post = make_pre_post_processors(self.policy.config, pretrained_path=str(path))
        c = self.policy.config
        self.n_obs_steps, self.horizon, self.n_action_steps = c.n_obs_steps, c.horizon, c.n_action_steps
        self.action_dim = c.action_feature.shape[0]
        self.default_steps = int(steps)
        # DDIM over the trained DDPM schedule (LeRobot's own DDIM option uses the same arguments)
        self.policy.diffusion.noise_scheduler = DDIMScheduler(
            num_train_timesteps=c.num_train_timesteps, beta_start=c.beta_start, beta_end=c.beta_end,
            beta_schedule=c.beta_schedule, clip_sample=c.clip_sample, clip_sample_range=c.clip_sample_range,
            prediction_type=c.prediction_type)
        self.last_info = {}

    @torch.no_grad()
    def predict_chunk(self, obs, steps=None, generators=None):
        k = int(steps or self.default_steps)
        if self.inputs:
            batch = {f: torch.from_numpy(np.concatenate([np.asarray(obs[k], np.float32) for k in keys], -1))
                     for f, keys in self.inputs.items()}
        elif self.image_keys:
            frames = torch.from_numpy(np.ascontiguousarray(obs["rgb"]))     # LeRobot's observation.image
            batch = {"observation.state": torch.from_numpy(np.asarray(obs["ee_pos"], np.float32)),
                     "observation.image": frames.permute(0, 1, 4, 2, 3).float() / 255.0}
        else:
            batch = {"observation.state": torch.from_numpy(np.asarray(obs["ee_pos"], np.float32)),
                     "observation.environment_state": torch.from_numpy(env_state(obs["cube_pose"]))}
        batch = self.pre(batch)
        if self.policy.config.image_features:       # as LeRobot's select_action stacks its cameras
            batch["observation.images"] = torch.stack([batch[f] for f in self.policy.config.image_features], -4)
        d = self.policy.diffusion
        d.num_inference_steps = k
        b = batch["observation.state"].shape[0]
        noise = None
        if generators is not None:
            noise = torch.stack([torch.randn((self.horizon, self.action_dim), generator=g) for g in generators])
        actions = d.conditional_sample(b, global_cond=d._prepare_global_conditioning(batch), noise=noise)
        actions = self.post(actions)
        self.last_info = {"steps": k, "nfe": k}
        return actions.numpy().astype(np.float32)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("checkpoint", type=Path)
    ap.add_argument("--dataset", type=Path, required=True, help="the LeRobot dataset it was trained on")
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--port", type=int, default=5561)
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--threads", type=int, default=0)
    ap.add_argument("--time", type=int, default=0, metavar="N",
                    help="instead of serving: time N in-process calls at batch 1 for K = 10 and 1, print JSON")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    peer = read_peer(args.dataset)
    policy = LeRobotDiffusion(args.checkpoint, args.steps, peer["inputs"] if is_gym(peer) else None)
    cameras = policy.image_keys
    shapes = obs_shapes(peer)
    zeros = {k: np.zeros((1, policy.n_obs_steps, *v), np.uint8 if k in cameras else np.float32)
             for k, v in shapes.items()}
    weights = args.checkpoint / "model.safetensors"
    fp = hashlib.sha256(weights.read_bytes()).hexdigest()[:16] + f"-ddim{args.steps}"
    desc = description(policy, peer["meta"], obs_shapes=shapes,
                       name=f"lerobot:{args.checkpoint}", fingerprint=fp, kind="lerobot-diffusion",
                       sampler="ddim")
    if args.time:
        obs = {k: np.full_like(v, 90 if k in cameras else 0.3) for k, v in zeros.items()}
        out = {"threads": torch.get_num_threads(), "calls": args.time, "median_ms": {}}
        for k in (10, 1):
            times = []
            for i in range(args.time + 10):
                t = time.perf_counter()
                policy.predict_chunk(obs, steps=k, generators=[torch.Generator().manual_seed(i)])
                times.append(1000 * (time.perf_counter() - t))
            out["median_ms"][str(k)] = float(np.median(times[10:]))
        print(json.dumps(out))
        return
    t = time.perf_counter()
    policy.predict_chunk(zeros)
    print(f"warm-up call {1000 * (time.perf_counter() - t):.1f} ms", flush=True)
    serve_policy(policy, desc, args.host, args.port, announce=lambda line: print(line, flush=True))


if __name__ == "__main__":
    main()
