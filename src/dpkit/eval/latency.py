"""Latency profiles: what a policy call costs on a named device, as a function of its work.

In the time-critical task every policy call costs simulated time. ``measured`` charges
the wall time of the call on this machine, ``fixed`` one constant for every call; a
``profile`` charges

    latency = a + b * NFE + c * (batch - 1)          seconds

for a call with NFE network evaluations per chunk (the policy's sampler says how many
its K steps take) serving ``batch`` envs, so that a 10-step teacher pays ten U-Net
passes where a 1-step student pays one, reproducibly and for a device that is not
this one. A profile is a JSON object ``{"name", "a_s", "b_s", "c_s", "source"}``; it
is named (one shipped here) or read from a file that :func:`fit_profile` wrote.

``rtx3080-seed`` is fitted to the two call times the reference thesis reports on its
RTX 3080 (docs/design.md): 0.154 s at K = 10 and about 0.053 s at K = 2. Two points
and a straight line: b = (0.154 - 0.053) / (10 - 2) = 0.012625 s per network
evaluation, a = 0.053 - 2 b = 0.02775 s (encoder, transfers and the rest of a call);
its batch term is unknown and left at 0.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from dpkit.config import DpkitError

SHIPPED = {
    "rtx3080-seed": {"name": "rtx3080-seed", "a_s": 0.053 - 2 * (0.154 - 0.053) / 8, "b_s": (0.154 - 0.053) / 8,
                     "c_s": 0.0, "source": "the reference thesis's RTX 3080: 0.154 s at K=10, ~0.053 s at K=2"},
}


def load_profile(spec: str) -> dict:
    """A shipped profile by name, or a profile JSON file."""
    if spec in SHIPPED:
        return dict(SHIPPED[spec])
    path = Path(spec)
    if not path.is_file():
        raise DpkitError(f"unknown latency profile '{spec}' (shipped: {', '.join(SHIPPED)}; or a JSON file)")
    try:
        prof = json.loads(path.read_text())
        out = {"name": str(prof.get("name", path.stem)), "a_s": float(prof["a_s"]), "b_s": float(prof["b_s"]),
               "c_s": float(prof.get("c_s", 0.0)), "source": str(prof.get("source", path))}
    except (ValueError, KeyError, TypeError) as exc:
        raise DpkitError(f"latency profile {path}: not a profile ({type(exc).__name__}: {exc})") from None
    if not all(np.isfinite([out["a_s"], out["b_s"], out["c_s"]])) or min(out["a_s"], out["b_s"], out["c_s"]) < 0:
        raise DpkitError(f"latency profile {path}: a_s, b_s and c_s must be finite and non-negative")
    return out


def charge(profile: dict, nfe: int, batch: int = 1) -> float:
    """Seconds of simulated time one call costs under ``profile``."""
    return profile["a_s"] + profile["b_s"] * float(nfe) + profile["c_s"] * max(0, int(batch) - 1)


def fit_profile(samples: list[tuple[int, int, float]], name: str, source: str) -> dict:
    """Least-squares a, b (and c where batches differ) from (nfe, batch, seconds) samples."""
    a = np.asarray(samples, dtype=np.float64)
    if len(a) < 2 or len(set(a[:, 0])) < 2:
        raise DpkitError("fitting a latency profile needs calls at two or more step counts")
    cols = [np.ones(len(a)), a[:, 0]]
    batched = len(set(a[:, 1])) > 1
    if batched:
        cols.append(a[:, 1] - 1)
    coef, *_ = np.linalg.lstsq(np.stack(cols, axis=1), a[:, 2], rcond=None)
    coef = np.maximum(coef, 0.0)
    return {"name": name, "a_s": float(coef[0]), "b_s": float(coef[1]), "c_s": float(coef[2]) if batched else 0.0,
            "source": source, "samples": [[int(n), int(b), float(s)] for n, b, s in samples]}


def measure_profile(checkpoint: str, steps: list[int], runs: int = 20, threads: int = 1,
                    name: str = "cpu-here", log=print) -> dict:
    """Time ``predict_chunk`` of ``checkpoint`` at batch 1 on a real observation of its env
    for every K of ``steps`` (3 warm-up calls, then the median of ``runs``) and fit
    ``a + b * NFE``: this machine's profile, as ``--latency profile --latency_profile FILE``
    reads it. Run alone: other jobs inflate it."""
    import statistics
    import time

    import torch

    from dpkit.envs.push_cube import PushCubeEnv
    from dpkit.eval.config import EvalConfig, env_config_for
    from dpkit.factory import load_policy
    from dpkit.policy.checkpoint import read_meta
    from dpkit.provenance import versions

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
