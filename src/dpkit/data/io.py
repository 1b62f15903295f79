"""Stores in and out: folders of per-episode ``.npz`` files (no extra needed).

An npz folder holds one file per episode, read in file-name order. In each file
every array with a leading time axis is a data key; a 0-d array is a per-episode
number (``meta/<name>``). ``np.load`` runs with ``allow_pickle=False``: object
arrays are refused, never unpickled. ``dpkit export --format npz`` also writes
``dataset.json`` with the store's attributes, so an export imports back to the
same store (the round trip is tested).

An imported store declares its keys (docs/store-schema.md): the ones given, or
guessed: ``action`` is the action, uint8 (T, H, W, C) arrays are images, other
(T, D) arrays are low-dim observations, except bookkeeping names (reward, done,
timestamps, indices).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from dpkit.config import DpkitError
from dpkit.data.store import EpisodeStore
from dpkit.envs.config import IMAGE_KEYS
from dpkit.outputs import prepare_output, write_marker

DATASET_JSON = "dataset.json"
NOT_OBSERVATIONS = {"reward", "rewards", "done", "dones", "terminated", "truncated", "terminal", "timeout",
                    "is_success", "success", "discount", "timestamp", "frame_index", "index", "episode_index",
                    "task_index"}
_STORE_OWN = ("schema_version", "format")
PUSH_CUBE_LOWDIM = ("ee_pos", "cube_pose", "joints")


def is_image(arr: np.ndarray) -> bool:
    """uint8 (T, H, W, C) with C in 1, 3, 4."""
    return arr.dtype == np.uint8 and arr.ndim == 4 and arr.shape[-1] in (1, 3, 4)


def declare_keys(arrays: dict[str, np.ndarray], lowdim=(), images=(), action: str = "") -> dict:
    """The ``observation_keys`` / ``action_key`` attributes of a store with these arrays."""
    keys = set(arrays)
    for name in [*lowdim, *images, *([action] if action else [])]:
        if name not in keys:
            raise DpkitError(f"declared key '{name}' is not in the data (keys: {', '.join(sorted(keys))})")
    action = action or ("action" if "action" in keys else "")
    if not images:
        images = [k for k in sorted(keys) if k != action and is_image(arrays[k])]
    if not lowdim:
        lowdim = [k for k in sorted(keys) if k != action and k not in images and arrays[k].ndim == 2
                  and arrays[k].dtype.kind in "fiu" and k.lower() not in NOT_OBSERVATIONS
                  and not k.startswith("next.")]
    out = {"observation_keys": {"lowdim": list(lowdim), "image": list(images)}}
    if action:
        out["action_key"] = action
    return out


def store_keys(store: EpisodeStore) -> tuple[dict, str]:
    """({"lowdim": [...], "image": [...]}, action key) of any store: declared, or the
    push-cube recorder's keys, or guessed from the arrays' shapes."""
    attrs = store.attrs
    action = attrs.get("action_key") or ("action" if "action" in store.keys else "")
    declared = attrs.get("observation_keys")
    if isinstance(declared, dict):
        return {"lowdim": list(declared.get("lowdim", [])), "image": list(declared.get("image", []))}, action
    if attrs.get("env_config"):                  # a push-cube recording (docs/store-schema.md)
        return ({"lowdim": [k for k in PUSH_CUBE_LOWDIM if k in store.keys],
                 "image": [k for k in IMAGE_KEYS if k in store.keys]}, action)
    shapes = {k: np.empty((1, *store.array(k).shape[1:]), store.array(k).dtype) for k in store.keys}
    return declare_keys(shapes, action=action)["observation_keys"], action


def check_key(name: str, where: str) -> None:
    """A name that can be a store key: one path component that zarr does not reserve
    (``zarr.json`` would be read as the data group's own metadata)."""
    if (not name or "/" in name or "\\" in name or "\x00" in name or name.startswith(".")
            or name.startswith("__") or name.lower() == "zarr.json"):
        raise DpkitError(f"{where}: '{name}' cannot be a store key (no '/', no leading '.' or '__', "
                         f"not 'zarr.json')")


def prepare_out(out: str | Path, overwrite: bool, what: str, inputs=()) -> Path:
    """Make ``out`` ready for a new store (``what="store"``) or export folder, and leave
    it absent (the writer creates it): an existing output is refused without
    ``overwrite`` and replaced with it only if dpkit wrote one of the same kind; an
    output overlapping ``inputs`` is refused (:func:`dpkit.outputs.prepare_output`)."""
    return prepare_output(out, "store" if what == "store" else "export", overwrite, inputs, create=False)


def _meta_value(value: np.ndarray, where: str):
    if value.dtype.kind == "b":
        return int(value)
    if value.dtype.kind in "iu":
        return int(value)
    if value.dtype.kind == "f":
        return float(value)
    raise DpkitError(f"{where}: per-episode value of dtype {value.dtype} (numbers only)")


def read_npz(path: Path) -> tuple[dict[str, np.ndarray], dict[str, float]]:
    """(data arrays, per-episode numbers) of one episode file."""
    import zipfile
    if not zipfile.is_zipfile(path):           # np.load would take it for a pickle
        raise DpkitError(f"{path}: not a readable .npz file (not a zip archive)")
    try:
        with np.load(path, allow_pickle=False) as z:
            items = {k: np.asarray(z[k]) for k in z.files}
    except ValueError as exc:
        if "pickle" in str(exc).lower():
            raise DpkitError(f"{path}: holds object arrays (pickled); dpkit reads plain arrays only") from None
        raise DpkitError(f"{path}: not a readable .npz file ({exc})") from None
    except (OSError, EOFError, zipfile.BadZipFile) as exc:
        raise DpkitError(f"{path}: not a readable .npz file ({exc})") from None
    data, meta = {}, {}
    for key, value in items.items():
        check_key(key, str(path))
        if value.ndim == 0:
            meta[key] = _meta_value(value, f"{path}: {key}")
        else:
            data[key] = value
    if not data:
        raise DpkitError(f"{path}: no arrays with a time axis")
    lengths = {k: len(v) for k, v in data.items()}
    if len(set(lengths.values())) != 1:
        a, b = sorted(lengths.items(), key=lambda kv: kv[1])[::len(lengths) - 1]
        raise DpkitError(f"{path}: arrays differ in length ({a[0]}: {a[1]}, {b[0]}: {b[1]} steps)")
    return data, meta


def import_npz(src: str | Path, out: str | Path, lowdim=(), images=(), action: str = "",
               overwrite: bool = False) -> EpisodeStore:
    src = Path(src)
    files = sorted(src.glob("*.npz"))
    if not files:
        raise DpkitError(f"no .npz files in {src}")
    attrs: dict = {}
    saved = src / DATASET_JSON
    if saved.is_file():
        try:
            attrs = dict(json.loads(saved.read_text()).get("attrs") or {})
        except (ValueError, AttributeError):
            raise DpkitError(f"{saved}: not readable JSON") from None
    first = read_npz(files[0])
    described = "observation_keys" in attrs or bool(attrs.get("env_config"))   # a dpkit export
    if lowdim or images or action or not described:
        attrs.update(declare_keys(first[0], lowdim, images, action))
    attrs = {k: v for k, v in attrs.items() if k not in _STORE_OWN}
    attrs["source"] = {"format": "npz", "path": str(src), "files": len(files)}
    store = EpisodeStore.create(prepare_out(out, overwrite, "store", inputs=[src]), attrs)
    try:
        for path in files:
            data, meta = first if path == files[0] else read_npz(path)
            try:
                store.append_episode(data, meta)
            except DpkitError as exc:
                raise DpkitError(f"{path.name}: {exc}") from None
    except BaseException:                       # a failed import leaves no half-made store
        import shutil
        shutil.rmtree(store.path, ignore_errors=True)
        raise
    return store


def export_npz(data: str | Path, out: str | Path, overwrite: bool = False, exclude=()) -> Path:
    store = EpisodeStore.open(data)
    out = prepare_out(out, overwrite, "export folder", inputs=[data])
    out.mkdir(parents=True)
    write_marker(out, "export")
    metas = {name: store.meta(name) for name in store.meta_keys if name != "episode_crc"}
    width = max(6, len(str(store.n_episodes)))
    for i in range(store.n_episodes):
        arrays = store.episode(i, [k for k in store.keys if k not in exclude])
        clash = [k for k in metas if k in arrays]
        if clash:
            raise DpkitError(f"meta/{clash[0]} and data/{clash[0]} share a name; npz cannot hold both")
        arrays.update({k: np.asarray(v[i]) for k, v in metas.items()})
        np.savez_compressed(out / f"episode_{i:0{width}d}.npz", **arrays)
    attrs = {k: v for k, v in store.attrs.items() if k not in _STORE_OWN}
    (out / DATASET_JSON).write_text(json.dumps({"format": "dpkit-npz", "episodes": store.n_episodes,
                                                "attrs": attrs}, indent=1))
    return out
