"""Measure this machine's latency profile for the time-critical task: a + b * NFE per call.

    python benchmarks/latency_profile.py CKPT [--steps 1,2,4,10] [--runs 20] [--threads 1]
        [--name cpu-here] [--out benchmarks/results/latency_profile_cpu.json]

Times ``predict_chunk`` of the checkpoint at batch 1 on a real observation of its env
for every K of ``--steps`` (after warm-up calls; the median of ``--runs``), fits
``a + b * NFE`` by least squares (dpkit.eval.latency.fit_profile) and writes the
profile JSON that ``dpkit eval --latency profile --latency_profile FILE`` reads. Run it
on the machine whose speed the evaluation should charge, alone (other jobs inflate it).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import numpy as np
import torch

from dpkit.envs.push_cube import PushCubeEnv
from dpkit.eval.config import EvalConfig, env_config_for
from dpkit.eval.latency import fit_profile
from dpkit.factory import load_policy
from dpkit.policy.checkpoint import read_meta
from dpkit.provenance import versions


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("checkpoint")
    ap.add_argument("--steps", default="1,2,4,10")
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--threads", type=int, default=1, help="torch threads (evaluation workers use 1)")
    ap.add_argument("--name", default="cpu-here")
    ap.add_argument("--out", default="benchmarks/results/latency_profile_cpu.json")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    policy = load_policy(args.checkpoint)
    env = PushCubeEnv(env_config_for(EvalConfig(checkpoints=[args.checkpoint], out="-"), read_meta(args.checkpoint)))
    env.render_frames = True
    obs, _ = env.reset(seed=0)
    hist = {k: np.stack([obs[k]] * policy.n_obs_steps)[None] for k in policy.obs_keys}
    samples = []
    for k in [int(s) for s in args.steps.split(",")]:
        for _ in range(3):
            policy.predict_chunk(hist, steps=k)
        times = []
        for _ in range(args.runs):
            t = time.perf_counter()
            policy.predict_chunk(hist, steps=k)
            times.append(time.perf_counter() - t)
        samples.append((policy.nfe(k), 1, statistics.median(times)))
        print(f"K={k:3d} (NFE {policy.nfe(k)}): {1000 * samples[-1][2]:.2f} ms", flush=True)
    env.close()
    prof = fit_profile(samples, args.name, f"{args.checkpoint} at batch 1, {args.threads} thread(s), "
                                           f"median of {args.runs}")
    prof["versions"] = versions()
    print(f"profile {args.name}: a = {1000 * prof['a_s']:.2f} ms, b = {1000 * prof['b_s']:.2f} ms per NFE")
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(prof, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
