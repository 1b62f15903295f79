"""Training data for a policy: windows over a store, held in memory, batched."""

from __future__ import annotations

import hashlib

import numpy as np
import torch

from dpkit.config import DpkitError
from dpkit.data.integrity import check_before_training
from dpkit.data.store import EpisodeStore
from dpkit.data.windows import split_episodes, window_indices
from dpkit.policy.config import PolicyConfig
from dpkit.policy.features import lowdim_feature
from dpkit.policy.normalizer import Normalizer


def fingerprint(store: EpisodeStore) -> str:
    """Identifies a store's content cheaply (episode ends, checksums and keys)."""
    h = hashlib.sha256()
    h.update(np.asarray(store.episode_ends, dtype=np.int64).tobytes())
    if "episode_crc" in store.meta_keys:
        h.update(store.meta("episode_crc").astype(np.int64).tobytes())
    h.update(",".join(store.keys).encode())
    return h.hexdigest()[:16]


class PolicyData:
    """All arrays a policy trains on, and the windows of the train/validation split."""

    def __init__(self, store: EpisodeStore, cfg: PolicyConfig, val_fraction: float, seed: int):
        need = list(cfg.lowdim_keys) + list(cfg.image_keys) + [cfg.action_key]
        missing = [k for k in need if k not in store.keys]
        if missing:
            hint = " (record with --obs " + ",".join(["state"] + list(cfg.image_keys)) + ")" if cfg.image_keys else ""
            raise DpkitError(f"store {store.path} lacks data/{missing[0]} needed by obs "
                             f"{','.join(cfg.obs)}{hint}; it has {', '.join(store.keys)}")
        if store.n_episodes < 1:
            raise DpkitError(f"store {store.path} has no episodes")
        self.cfg = cfg
        try:
            self.arrays = store.load(need)
        except Exception as exc:    # an unreadable chunk (codec error)
            raise DpkitError(f"store {store.path}: cannot read its data: {type(exc).__name__}: "
                             f"{(str(exc).strip().splitlines() or [''])[0]}") from None
        # a deleted or corrupted chunk reads as zeros or garbage: check before training on it
        check_before_training(store, self.arrays)
        for key in list(cfg.lowdim_keys) + [cfg.action_key]:
            if self.arrays[key].ndim != 2:
                raise DpkitError(f"store {store.path}: data/{key} has shape {self.arrays[key].shape[1:]} per step; "
                                 f"low-dim inputs and actions need one vector (D,) per step")
        for key in cfg.image_keys:
            a = self.arrays[key]
            if a.dtype != np.uint8 or a.ndim != 4 or a.shape[-1] != 3:
                raise DpkitError(f"store {store.path}: data/{key} is {a.dtype} {a.shape[1:]} per step; "
                                 f"image inputs need uint8 (H, W, 3)")
        for key in cfg.lowdim_keys:
            self.arrays[key] = lowdim_feature(key, self.arrays[key], cfg.cube_yaw_features)
        self.arrays[cfg.action_key] = self.arrays[cfg.action_key].astype(np.float32)
        self.train_episodes, self.val_episodes = split_episodes(store.n_episodes, val_fraction, seed)
        pad_before, pad_after = cfg.n_obs_steps - 1, cfg.n_action_steps - 1
        ends = store.episode_ends
        self.train_windows = window_indices(ends, cfg.horizon, pad_before, pad_after, self.train_episodes)
        self.val_windows = window_indices(ends, cfg.horizon, pad_before, pad_after, self.val_episodes)
        train_rows = np.unique(self.train_windows)
        self.normalizer = Normalizer.fit({k: self.arrays[k][train_rows]
                                          for k in cfg.lowdim_keys + (cfg.action_key,)})
        self.lowdim_dim = sum(self.arrays[k].shape[-1] for k in cfg.lowdim_keys)
        self.action_dim = self.arrays[cfg.action_key].shape[-1]
        self.fingerprint = fingerprint(store)

    def batch(self, windows: np.ndarray, normalizer: Normalizer | None = None):
        """Tensors for windows (B, horizon): images, low-dim (B, To, D), actions (B, T, A)."""
        norm = normalizer or self.normalizer
        to = self.cfg.n_obs_steps
        obs_rows = windows[:, :to]
        low = [norm.normalize(k, torch.from_numpy(self.arrays[k][obs_rows])) for k in self.cfg.lowdim_keys]
        images = {k: Normalizer.images(torch.from_numpy(self.arrays[k][obs_rows])) for k in self.cfg.image_keys}
        actions = norm.normalize(self.cfg.action_key, torch.from_numpy(self.arrays[self.cfg.action_key][windows]))
        return images, torch.cat(low, dim=-1), actions
