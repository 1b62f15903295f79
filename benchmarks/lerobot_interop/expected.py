"""The arrays of a dpkit store by the LeRobot names ``dpkit export`` gives them (NAME|EPISODE)."""

import sys

import numpy as np

from dpkit.data.io import store_keys
from dpkit.data.store import EpisodeStore

store = EpisodeStore.open(sys.argv[1])
declared, action = store_keys(store)
out = {}
for e in range(store.n_episodes):
    for key, arr in store.episode(e).items():
        if key == action:
            name = "action"
        elif key in declared.get("image", []):
            name = f"observation.images.{key}"
        elif key in declared.get("lowdim", []):
            name = f"observation.{key}"
        else:
            name = key
        out[f"{name}|{e}"] = arr
np.savez(sys.argv[2], **out)
