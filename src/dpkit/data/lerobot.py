"""LeRobotDataset folders in and out (format v3.0; v2.x folders are read too).

dpkit reads and writes the format itself (``dpkit.data.lerobot_v3``: pyarrow and PyAV), so
no ``lerobot`` install is needed and nothing is ever downloaded; a folder that is not a
complete dataset is a one-line error.

Import: every feature except LeRobot's bookkeeping columns (timestamp, indices)
becomes a store key of the same name (``observation.state``, ``action``,
``observation.images.top``: images as uint8 H x W x C). The store declares the
``observation.*`` features as its observations (cameras as images) and
``action`` as the action; ``fps``, tasks and the dataset's version go into its
attributes, each episode's index and task index into ``meta/``.

Export: declared low-dim keys become ``observation.<key>``, image keys
``observation.images.<key>`` (PNG frames in the parquet files, or one mp4 per camera with
``video``), the action ``action``; everything else keeps its name. ``meta/dpkit.json``
beside LeRobot's own metadata keeps the original names and shapes, the store's attributes and
per-episode numbers, so an exported store imports back as it was.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

from dpkit.config import DpkitError
from dpkit.data.io import check_key, declare_keys, is_image, prepare_out, store_keys
from dpkit.data.lerobot_v3 import BOOKKEEPING, LeRobotFolder, read_json
from dpkit.data.lerobot_v3_writer import V3Writer
from dpkit.data.store import EpisodeStore

DPKIT_JSON = "dpkit.json"
_STORE_OWN = ("schema_version", "format")


def import_lerobot(src: str | Path, out: str | Path, lowdim=(), images=(), action: str = "",
                   overwrite: bool = False) -> EpisodeStore:
    src = Path(src)
    folder = LeRobotFolder(src)
    features = folder.features
    cameras = set(folder.images) | set(folder.videos)
    names = [k for k, (dtype, _) in features.items() if k not in BOOKKEEPING and dtype != "string"]
    saved = {}
    if (src / "meta" / DPKIT_JSON).is_file():
        saved = read_json(src / "meta" / DPKIT_JSON)
        if not isinstance(saved, dict):
            raise DpkitError(f"{src}: meta/{DPKIT_JSON} is not a mapping")
    rename = dict(saved.get("keys") or {})         # LeRobot name -> dpkit name
    shapes = dict(saved.get("shapes") or {})       # dpkit name -> per-step shape
    for name in names:
        rename.setdefault(name, name)
        if not isinstance(rename[name], str):
            raise DpkitError(f"{src}: meta/{DPKIT_JSON}: the store key of '{name}' is not a string")
        check_key(rename[name], f"{src}: feature '{name}'")   # names from the source's metadata
    if len({rename[n] for n in names}) != len(names):
        raise DpkitError(f"{src}: two features map to one store key")
    attrs: dict = {k: v for k, v in (saved.get("attrs") or {}).items() if k not in _STORE_OWN}
    attrs.update({"fps": folder.fps, "tasks": folder.tasks,
                  "source": {"format": "lerobot", "path": str(src), "codebase_version": folder.version,
                             "robot_type": folder.info.get("robot_type")}})
    episode_meta = saved.get("episode_meta") or {}
    if not isinstance(episode_meta, dict):
        raise DpkitError(f"{src}: meta/{DPKIT_JSON}: episode_meta is not a mapping")
    for name in episode_meta:
        check_key(str(name), f"{src}: meta/{DPKIT_JSON} episode meta")
    if not folder.episodes:
        raise DpkitError(f"{src}: the dataset has no episodes")
    store = None
    for e, ep in enumerate(folder.episodes):
        columns = folder.frames(ep)
        arrays = {}
        for name in names:
            key = rename[name]
            arr = folder.video(ep, name) if name in folder.videos else columns.get(name)
            if arr is None:
                raise DpkitError(f"{src}: episode {ep['episode_index']} has no column '{name}'")
            shape = shapes.get(key)
            if isinstance(shape, list) and all(isinstance(s, int) for s in shape) \
                    and int(np.prod(shape)) == int(np.prod(arr.shape[1:])):
                arr = arr.reshape((len(arr),) + tuple(shape))
            arrays[key] = np.ascontiguousarray(arr)
        if store is None:
            if lowdim or images or action or "observation_keys" not in attrs:
                obs = [rename[n] for n in names if n.startswith("observation.") and n not in cameras
                       and arrays[rename[n]].ndim == 2]
                cams = [rename[n] for n in names if n in cameras]
                declared = declare_keys(arrays, lowdim or obs, images or cams,
                                        action or ("action" if "action" in arrays else ""))
                if not (lowdim or obs):
                    declared["observation_keys"]["lowdim"] = []
                attrs.update(declared)
            store = EpisodeStore.create(prepare_out(out, overwrite, "store"), attrs)
        task = columns.get("task_index")
        meta = {"episode_index": int(ep["episode_index"]), "task_index": int(task[0]) if task is not None else 0}
        for name, values in episode_meta.items():
            if isinstance(values, list) and e < len(values):
                meta[name] = values[e]
        store.append_episode(arrays, meta)
    return store


def lerobot_names(store: EpisodeStore, keys) -> dict[str, str]:
    """dpkit key -> the LeRobot feature name an export gives it."""
    declared, action_key = store_keys(store)
    names = {}
    for key in keys:
        if key == action_key:
            names[key] = "action"
        elif key in declared.get("image", []):
            names[key] = key if key.startswith("observation.") else f"observation.images.{key}"
        elif key in declared.get("lowdim", []):
            names[key] = key if key.startswith("observation.") else f"observation.{key}"
        else:
            names[key] = key
    return names


def _lerobot_feature(arr: np.ndarray, video: bool) -> tuple[str, tuple]:
    shape = tuple(int(s) for s in arr.shape[1:])
    if arr.dtype == np.uint8 and len(shape) == 3 and shape[-1] == 3:
        return ("video" if video else "image"), shape
    return str(arr.dtype), (int(np.prod(shape)) if shape else 1,)


def export_lerobot(data: str | Path, out: str | Path, fps: float = 0, task: str = "", video: bool = False,
                   overwrite: bool = False, exclude=()) -> Path:
    store = EpisodeStore.open(data)
    attrs = store.attrs
    keys = [k for k in store.keys if k not in exclude]
    names = lerobot_names(store, keys)
    clash = [n for n in names.values() if n in BOOKKEEPING or list(names.values()).count(n) > 1]
    if clash:
        raise DpkitError(f"store key maps to the LeRobot name '{clash[0]}' twice or onto a reserved column")
    sample = store.episode(0, keys) if store.n_episodes else {}
    features = {names[k]: _lerobot_feature(sample[k], video) for k in keys} if sample else {}
    fps = fps or attrs.get("fps") or (attrs.get("env_config") or {}).get("control_hz") or 10
    if not 0 < float(fps) < 10_000:
        raise DpkitError(f"--fps {fps}: not a positive frame rate")
    out = prepare_out(out, overwrite, "export folder")
    try:
        writer = V3Writer(out, float(fps), features, robot_type=attrs.get("robot_type"))
        tasks = list(attrs.get("tasks") or [])
        task_index = store.meta("task_index").astype(int) if "task_index" in store.meta_keys else None
        for i in range(store.n_episodes):
            ep = store.episode(i, keys)
            text = task or (tasks[task_index[i]] if task_index is not None and 0 <= task_index[i] < len(tasks)
                            else attrs.get("task") or "dpkit episode")
            writer.add_episode({names[k]: v if is_image(v) else v.reshape(len(v), -1) for k, v in ep.items()},
                               str(text))
        writer.close()
        episode_meta = {name: store.meta(name).tolist() for name in store.meta_keys
                        if name not in ("episode_crc", "episode_index", "task_index")}
        (out / "meta" / DPKIT_JSON).write_text(json.dumps(
            {"keys": {v: k for k, v in names.items()},
             "shapes": {k: list(sample[k].shape[1:]) for k in keys},
             "episode_meta": episode_meta,
             "attrs": {k: v for k, v in attrs.items() if k not in _STORE_OWN + ("source",)}}, indent=1))
    except BaseException:
        shutil.rmtree(out, ignore_errors=True)      # no half-written dataset left behind
        raise
    return out
