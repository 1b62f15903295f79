"""LeRobot 0.6.1's DiffusionPolicy at dpkit's chi2023 size, timed in LeRobot's own venv.

    /work/lerobot-venv/bin/python benchmarks/peer/lerobot_timing.py --ks 100,10,2,1 --batches 1 \
        --runs 10 --threads 2 [--train-runs 3]

Builds the policy from its config (no download: ``pretrained_backbone_weights=None``): one
96x96 RGB camera cropped to 84, a 2-dim state, 2-dim actions, obs 2 / horizon 16 / 8 actions,
ResNet-18 with GroupNorm, U-Net (256, 512, 1024), DDIM. Prints one JSON line: median ms of the
encoder pass (``_prepare_global_conditioning``), one U-Net forward, a chunk at each K
(``generate_actions``) per batch size, and training samples/s at batch 64 (``compute_loss`` +
backward + AdamW). ``benchmarks/vs_lerobot.py`` runs it between rounds of dpkit's own timing.
"""

import argparse
import json
import os
import statistics
import time

os.environ["HF_HUB_OFFLINE"] = "1"

import torch  # noqa: E402
from lerobot.configs.types import FeatureType, PolicyFeature  # noqa: E402
from lerobot.policies.diffusion.configuration_diffusion import DiffusionConfig  # noqa: E402
from lerobot.policies.diffusion.modeling_diffusion import DiffusionPolicy  # noqa: E402


def median_ms(fn, runs, warmup=1):
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1000 * statistics.median(times)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ks", default="100,10,2,1")
    ap.add_argument("--batches", default="1")
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--train-runs", type=int, default=3)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    cfg = DiffusionConfig(
        input_features={"observation.state": PolicyFeature(type=FeatureType.STATE, shape=(2,)),
                        "observation.image": PolicyFeature(type=FeatureType.VISUAL, shape=(3, 96, 96))},
        output_features={"action": PolicyFeature(type=FeatureType.ACTION, shape=(2,))},
        n_obs_steps=2, horizon=16, n_action_steps=8, drop_n_last_frames=7, crop_shape=(84, 84),
        pretrained_backbone_weights=None, use_group_norm=True, down_dims=(256, 512, 1024),
        noise_scheduler_type="DDIM", num_inference_steps=10)
    policy = DiffusionPolicy(cfg).eval()
    d = policy.diffusion
    out = {"parameters": sum(p.numel() for p in policy.parameters()), "torch": torch.__version__,
           "threads": torch.get_num_threads(), "batches": {}}
    for b in [int(x) for x in a.batches.split(",")]:
        batch = {"observation.state": torch.rand(b, 2, 2) * 2 - 1,
                 "observation.images": torch.rand(b, 2, 1, 3, 96, 96)}
        row = {"k": {}}
        with torch.no_grad():
            cond = d._prepare_global_conditioning(batch)
            x = torch.randn(b, 16, 2)
            t = torch.full((b,), 50, dtype=torch.long)
            row["encoder_ms"] = median_ms(lambda: d._prepare_global_conditioning(batch), a.runs)
            row["unet_forward_ms"] = median_ms(lambda: d.unet(x, t, global_cond=cond), a.runs)
            for k in [int(x) for x in a.ks.split(",")]:
                d.num_inference_steps = k
                runs = a.runs if k < 100 else max(2, a.runs // 4)
                row["k"][str(k)] = median_ms(lambda: d.generate_actions(batch), runs)
        out["batches"][str(b)] = row
    policy.train()
    opt = torch.optim.AdamW(policy.parameters(), lr=1e-4)
    tb = {"observation.state": torch.rand(64, 2, 2) * 2 - 1, "observation.images": torch.rand(64, 2, 1, 3, 96, 96),
          "action": torch.rand(64, 16, 2) * 2 - 1, "action_is_pad": torch.zeros(64, 16, dtype=torch.bool)}

    def step():
        loss = d.compute_loss(tb)
        opt.zero_grad()
        loss.backward()
        opt.step()
    out["train_samples_per_s"] = 64 / (median_ms(step, a.train_runs) / 1000)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
