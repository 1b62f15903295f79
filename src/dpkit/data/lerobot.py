"""LeRobotDataset folders in and out, through the ``lerobot`` library (optional extra).

Only local folders: the hub is switched off (``HF_HUB_OFFLINE=1``) before the
library loads, and a folder that is not a complete dataset is an error, never a
download. Without the library, a one-line error names the extra to install.

Import: every feature except LeRobot's bookkeeping columns (timestamp, indices)
becomes a store key of the same name (``observation.state``, ``action``,
``observation.images.top``: images as uint8 H x W x C). The store declares the
``observation.*`` features as its observations (cameras as images) and
``action`` as the action; ``fps``, tasks and the dataset's version go into its
attributes, each episode's index and task index into ``meta/``.

Export: declared low-dim keys become ``observation.<key>``, image keys
``observation.images.<key>`` (PNG frames, or videos with ``video``), the action
``action``; everything else keeps its name. ``meta/dpkit.json`` beside LeRobot's
own metadata keeps the original names, the store's attributes and per-episode
numbers, so an exported store imports back as it was.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np

from dpkit.config import DpkitError
from dpkit.data.io import check_key, declare_keys, is_image, prepare_out, store_keys
from dpkit.data.store import EpisodeStore

EXTRA = "pip install 'dpkit[lerobot]'"
BOOKKEEPING = ("timestamp", "frame_index", "episode_index", "index", "task_index")
DPKIT_JSON = "dpkit.json"
_STORE_OWN = ("schema_version", "format")


def lerobot_dataset_class():
    """``LeRobotDataset`` (new or old module path), with the hub offline."""
    os.environ["HF_HUB_OFFLINE"] = "1"
    try:
        import huggingface_hub.constants as hub
        hub.HF_HUB_OFFLINE = True        # already imported (by diffusers): switch it off there too
    except ImportError:
        pass
    try:
        from lerobot.datasets.lerobot_dataset import LeRobotDataset
    except ImportError as first:
        try:
            from lerobot.common.datasets.lerobot_dataset import LeRobotDataset
        except ImportError:
            raise DpkitError(f"LeRobot datasets need the optional extra 'lerobot' ({EXTRA}); "
                             f"importing it failed: {first}") from None
    return LeRobotDataset


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return f"{type(exc).__name__}: {text.splitlines()[0]}" if text else type(exc).__name__


def _task_names(tasks) -> list[str]:
    """Task strings by task index, from a v3 DataFrame (index: task) or a v2 dict."""
    if tasks is None:
        return []
    if hasattr(tasks, "iterrows"):
        pairs = {int(row["task_index"]): str(name) for name, row in tasks.iterrows()}
    else:
        pairs = {int(k): str(v) for k, v in dict(tasks).items()}
    return [pairs.get(i, "") for i in range(max(pairs) + 1)] if pairs else []


def _to_uint8_hwc(x) -> np.ndarray:
    """A frame as uint8 H x W x C (video frames come as float C x H x W in [0, 1])."""
    a = np.asarray(x.numpy() if hasattr(x, "numpy") else x)
    if a.dtype != np.uint8:
        if a.ndim == 3 and a.shape[0] in (1, 3, 4):
            a = np.moveaxis(a, 0, -1)
        a = np.clip(np.round(a * 255.0), 0, 255).astype(np.uint8)
    return a


def import_lerobot(src: str | Path, out: str | Path, lowdim=(), images=(), action: str = "",
                   overwrite: bool = False) -> EpisodeStore:
    src = Path(src)
    if not (src / "meta" / "info.json").is_file():
        raise DpkitError(f"{src}: not a LeRobot dataset folder (no meta/info.json)")
    LeRobotDataset = lerobot_dataset_class()
    try:
        ds = LeRobotDataset(f"local/{src.name}", root=src)
    except Exception as exc:  # noqa: BLE001 - the library raises many kinds; offline: never downloads
        raise DpkitError(f"{src}: cannot read the LeRobot dataset locally ({_first_line(exc)})") from None
    features = dict(ds.meta.features)
    cameras = set(getattr(ds.meta, "camera_keys", [])) | {k for k, f in features.items()
                                                          if f.get("dtype") in ("image", "video")}
    videos = {k for k, f in features.items() if f.get("dtype") == "video"}
    names = [k for k in features if k not in BOOKKEEPING and features[k].get("dtype") != "string"]
    saved = {}
    if (src / "meta" / DPKIT_JSON).is_file():
        saved = json.loads((src / "meta" / DPKIT_JSON).read_text())
    rename = dict(saved.get("keys") or {})         # LeRobot name -> dpkit name
    for name in names:
        rename.setdefault(name, name)
        if not isinstance(rename[name], str):
            raise DpkitError(f"{src}: meta/{DPKIT_JSON}: the store key of '{name}' is not a string")
        check_key(rename[name], f"{src}: feature '{name}'")   # names from the source's metadata
    if len({rename[n] for n in names}) != len(names):
        raise DpkitError(f"{src}: two features map to one store key")
    table = ds.hf_dataset.with_format("numpy")
    episode_index = np.asarray(table["episode_index"]).reshape(-1)
    order = np.argsort(np.asarray(table["index"]).reshape(-1), kind="stable")
    episode_index = episode_index[order]
    task_index = np.asarray(table["task_index"]).reshape(-1)[order] if "task_index" in table.column_names \
        else np.zeros(len(order), np.int64)
    columns = {}
    for name in names:
        if name in videos:
            continue
        col = table[name]
        col = np.stack(col) if isinstance(col, list) else np.asarray(col)
        columns[name] = col[order]
    bounds = np.flatnonzero(np.diff(episode_index)) + 1
    starts = np.concatenate([[0], bounds])
    ends = np.concatenate([bounds, [len(order)]])
    attrs: dict = {k: v for k, v in (saved.get("attrs") or {}).items() if k not in _STORE_OWN}
    attrs.update({"fps": float(ds.fps), "tasks": _task_names(getattr(ds.meta, "tasks", None)),
                  "source": {"format": "lerobot", "path": str(src),
                             "codebase_version": ds.meta.info.get("codebase_version"),
                             "robot_type": ds.meta.info.get("robot_type")}})
    episode_meta = saved.get("episode_meta") or {}
    if not isinstance(episode_meta, dict):
        raise DpkitError(f"{src}: meta/{DPKIT_JSON}: episode_meta is not a mapping")
    for name in episode_meta:
        check_key(str(name), f"{src}: meta/{DPKIT_JSON} episode meta")
    store = None
    for e, (a, b) in enumerate(zip(starts, ends)):
        arrays = {}
        for name in names:
            key = rename[name]
            if name in videos:
                arr = np.stack([_to_uint8_hwc(ds[int(order[i])][name]) for i in range(a, b)])
            else:
                arr = columns[name][a:b]
                if name in cameras:
                    arr = np.stack([_to_uint8_hwc(x) for x in arr]) if arr.dtype != np.uint8 else arr
                elif arr.dtype == object:
                    raise DpkitError(f"{src}: feature '{name}' is not numeric")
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
        meta = {"episode_index": int(episode_index[a]), "task_index": int(task_index[a])}
        for name, values in episode_meta.items():
            if e < len(values):
                meta[name] = values[e]
        store.append_episode(arrays, meta)
    if store is None:
        raise DpkitError(f"{src}: the dataset has no episodes")
    return store


def _feature(arr, video: bool) -> dict:
    shape = tuple(int(s) for s in arr.shape[1:])
    if arr.dtype == np.uint8 and len(shape) == 3 and shape[-1] in (1, 3, 4):
        return {"dtype": "video" if video else "image", "shape": shape, "names": ["height", "width", "channels"]}
    return {"dtype": str(arr.dtype), "shape": shape or (1,), "names": None}


def export_lerobot(data: str | Path, out: str | Path, fps: float = 0, task: str = "", video: bool = False,
                   overwrite: bool = False, exclude=()) -> Path:
    store = EpisodeStore.open(data)
    LeRobotDataset = lerobot_dataset_class()
    attrs = store.attrs
    declared, action_key = store_keys(store)
    keys = [k for k in store.keys if k not in exclude]
    names = {}                       # dpkit key -> LeRobot name
    for key in keys:
        if key == action_key:
            names[key] = "action"
        elif key in declared.get("image", []):
            names[key] = key if key.startswith("observation.") else f"observation.images.{key}"
        elif key in declared.get("lowdim", []):
            names[key] = key if key.startswith("observation.") else f"observation.{key}"
        else:
            names[key] = key
    clash = [n for n in names.values() if n in BOOKKEEPING or list(names.values()).count(n) > 1]
    if clash:
        raise DpkitError(f"store key maps to the LeRobot name '{clash[0]}' twice or onto a reserved column")
    features = {names[k]: _feature(store.array(k), video) for k in keys}
    fps = fps or attrs.get("fps") or (attrs.get("env_config") or {}).get("control_hz") or 10
    out = prepare_out(out, overwrite, "export folder")
    try:
        ds = LeRobotDataset.create(f"local/{out.name}", fps=int(round(float(fps))), features=features,
                                   root=out, use_videos=video)
    except Exception as exc:  # noqa: BLE001
        raise DpkitError(f"cannot create a LeRobot dataset in {out}: {_first_line(exc)}") from None
    try:
        _write_episodes(ds, store, keys, names, features, attrs, task)
    except BaseException:
        if hasattr(ds, "finalize"):
            try:
                ds.finalize()
            except Exception:  # noqa: BLE001 - the error that matters is the one being raised
                pass
        shutil.rmtree(out, ignore_errors=True)      # no half-written dataset left behind
        raise
    if hasattr(ds, "finalize"):
        ds.finalize()
    episode_meta = {name: store.meta(name).tolist() for name in store.meta_keys
                    if name not in ("episode_crc", "episode_index", "task_index")}
    (out / "meta" / DPKIT_JSON).write_text(json.dumps(
        {"keys": {v: k for k, v in names.items()}, "episode_meta": episode_meta,
         "attrs": {k: v for k, v in attrs.items() if k not in _STORE_OWN + ("source",)}}, indent=1))
    return out


def _write_episodes(ds, store: EpisodeStore, keys: list[str], names: dict, features: dict, attrs: dict,
                    task: str) -> None:
    tasks = list(attrs.get("tasks") or [])
    task_index = store.meta("task_index").astype(int) if "task_index" in store.meta_keys else None
    for i in range(store.n_episodes):
        ep = store.episode(i, keys)
        text = task or (tasks[task_index[i]] if task_index is not None and 0 <= task_index[i] < len(tasks)
                        else attrs.get("task") or "dpkit episode")
        for t in range(len(next(iter(ep.values())))):
            frame = {}
            for key, arr in ep.items():
                value = arr[t]
                if not is_image(arr):
                    value = np.asarray(value).reshape(features[names[key]]["shape"])
                frame[names[key]] = value
            frame["task"] = text
            ds.add_frame(frame)
        try:
            ds.save_episode()
        except TypeError as exc:
            # lerobot 0.4 writes shape-(1,) features with float(array), which numpy >= 2.4 refuses
            scalars = [k for k in keys if features[names[k]]["shape"] == (1,)]
            if "0-dimensional" in str(exc) and scalars:
                raise DpkitError(f"this lerobot/numpy pair cannot write per-step scalars ({', '.join(scalars)}); "
                                 f"leave them out with --exclude {','.join(scalars)}") from None
            raise
