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

