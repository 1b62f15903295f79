"""The arrays of a dpkit store by the LeRobot names ``dpkit export`` gives them (NAME|EPISODE)."""

import sys

import numpy as np

from dpkit.data.lerobot import lerobot_names
from dpkit.data.store import EpisodeStore

store = EpisodeStore.open(sys.argv[1])
names = lerobot_names(store, store.keys)
out = {}
for e in range(store.n_episodes):
    for key, arr in store.episode(e).items():
        out[f"{names[key]}|{e}"] = arr
np.savez(sys.argv[2], **out)
