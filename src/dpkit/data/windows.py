"""Training windows over an episode store (Chi et al. Fig. 2.9 of the seed).

A window is ``horizon`` consecutive steps of one episode: the first ``n_obs``
steps are the observation, all ``horizon`` steps the action chunk the policy
learns to predict. Windows never cross an episode boundary. At the edges the
episode is padded by repeating its first/last step: a window may start up to
``pad_before`` steps before the episode (default ``n_obs - 1``) and end up to
``pad_after`` steps after it (default ``n_action - 1``), so the first and last
steps are seen as often as any other.
"""

from __future__ import annotations

import numpy as np


def window_indices(episode_ends: np.ndarray, horizon: int, pad_before: int, pad_after: int,
                   episodes: np.ndarray | None = None) -> np.ndarray:
    """Global row indices of every window, shape (W, horizon).

    Row ``w`` lists, for each of the ``horizon`` steps of window ``w``, the row of
    the store to read; indices outside the episode are clamped to its first or last
    row (padding by repetition). ``episodes`` restricts to a subset (e.g. the
    training split).
    """
    ends = np.asarray(episode_ends, dtype=np.int64)
    starts = np.concatenate([[0], ends[:-1]])
    chosen = range(len(ends)) if episodes is None else episodes
    offsets = np.arange(horizon)
    out = []
    for e in chosen:
        s, t = int(starts[e]), int(ends[e])
        length = t - s
        first, last = -pad_before, length - horizon + pad_after
        last = max(last, first)       # a very short episode still gives one window
        idx = np.arange(first, last + 1)[:, None] + offsets[None, :]
        out.append(np.clip(idx, 0, length - 1) + s)
    if not out:
        return np.zeros((0, horizon), dtype=np.int64)
    return np.concatenate(out, axis=0)


def split_episodes(n_episodes: int, val_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A seeded split of episode indices into (train, validation)."""
    rng = np.random.default_rng(seed)
    order = rng.permutation(n_episodes)
    n_val = int(round(n_episodes * val_fraction))
    if n_episodes > 1:
        n_val = min(max(n_val, 1 if val_fraction > 0 else 0), n_episodes - 1)
    else:
        n_val = 0
    return np.sort(order[n_val:]), np.sort(order[:n_val])
