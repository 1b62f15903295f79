"""Measuring this machine's latency profile (``dpkit profile``): the median call of a
checkpoint at several step counts, fitted to ``a + b * NFE`` (:mod:`dpkit.eval.latency`)."""

from __future__ import annotations

import statistics
import time

import numpy as np
import torch

from dpkit.config import DpkitError
from dpkit.envs.push_cube import PushCubeEnv
from dpkit.eval.config import EvalConfig, env_config_for
from dpkit.eval.latency import fit_profile
from dpkit.factory import load_policy
from dpkit.policy.checkpoint import read_meta
from dpkit.provenance import versions


def measure_profile(checkpoint: str, steps: list[int], runs: int = 20, threads: int = 1,
                    name: str = "cpu-here", log=print) -> dict:
    """Time ``predict_chunk`` of ``checkpoint`` at batch 1 on a real observation of its env
    for every K of ``steps`` (3 warm-up calls, then the median of ``runs``) and fit
    ``a + b * NFE``: this machine's profile, as ``--latency profile --latency_profile FILE``
    reads it. Run alone: other jobs inflate it."""
    if len(set(steps)) < 2 or min(steps) < 1:
        raise DpkitError(f"a latency profile needs two or more step counts >= 1 (got {steps})")
    if runs < 1 or threads < 1:
        raise DpkitError("--runs and --threads must be at least 1")
    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        policy = load_policy(checkpoint)
        env = PushCubeEnv(env_config_for(EvalConfig(checkpoints=[checkpoint], out="-"), read_meta(checkpoint)))
        try:
            env.render_frames = True
            obs, _ = env.reset(seed=0)
        finally:
            env.close()
        hist = {k: np.stack([obs[k]] * policy.n_obs_steps)[None] for k in policy.obs_keys}
        samples = []
        for k in steps:
            for _ in range(3):
                policy.predict_chunk(hist, steps=k)
            times = []
            for _ in range(runs):
                t = time.perf_counter()
                policy.predict_chunk(hist, steps=k)
                times.append(time.perf_counter() - t)
            samples.append((policy.nfe(k), 1, statistics.median(times)))
            log(f"K={k:3d} (NFE {policy.nfe(k)}): {1000 * samples[-1][2]:.2f} ms")
    finally:
        torch.set_num_threads(before)
    prof = fit_profile(samples, name, f"{checkpoint} at batch 1, {threads} thread(s), median of {runs}")
    prof["versions"] = versions()
    return prof
