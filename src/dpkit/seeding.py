"""Seeds derived from seeds: every random draw in dpkit is a function of a few integers.

Episode seeds (recording and evaluation) and the per-step generators of training and
distillation all come from :class:`numpy.random.SeedSequence` over a tuple of
integers, so a run repeats exactly whatever interrupts, resumes or parallelises it.
"""

from __future__ import annotations

import numpy as np
import torch


def derive(*keys: int) -> int:
    """One 32-bit seed from a tuple of non-negative integers."""
    return int(np.random.SeedSequence([int(k) for k in keys]).generate_state(1)[0])


def episode_seed(seed: int, index: int) -> int:
    """The seed of episode (or recording attempt) ``index`` of a run seeded with ``seed``."""
    return derive(seed, index)


def generator(*keys: int) -> torch.Generator:
    """A torch generator seeded by :func:`derive` of ``keys``, e.g. (seed, step, rank)."""
    return torch.Generator().manual_seed(derive(*keys))
