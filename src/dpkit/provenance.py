"""The package versions a result was made with.

Recordings, checkpoints and evaluations are reproducible bit for bit within one
install (tests/test_record.py, tests/test_vary.py), but physics and numerics may differ
across versions of pybullet, numpy or torch (docs/foundation.md, "Determinism"). Every
store session, checkpoint and evaluation summary keeps these versions so that two
results that disagree can be traced to a changed install.
"""

from __future__ import annotations

import platform
from functools import lru_cache
from importlib import metadata

PACKAGES = ("dpkit", "numpy", "pybullet", "torch", "diffusers", "zarr", "scipy")


@lru_cache(maxsize=1)
def versions() -> dict[str, str]:
    """Python's and each package's installed version ('missing' when not installed)."""
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "missing"
    return out


__all__ = ["PACKAGES", "versions"]
