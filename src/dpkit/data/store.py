"""The episode store: one continuous zarr array per modality plus episode ends (docs/store-schema.md).

Layout (zarr v3, a directory)::

    DATA.zarr/
      data/<key>            (N, ...)  every step of every episode, back to back
      meta/episode_ends     (E,)      int64, exclusive end index of each episode
      meta/<name>           (E,)      per-episode numbers (seed, strategy code, ...)
      zarr.json             attributes: schema_version, env_config, recording, ...

Appending an episode is a small transaction: a journal file naming the old
lengths is written (atomically) before anything changes and removed after the
episode is complete. A store opened for writing with a journal present was
interrupted mid-append and is rolled back to the journal's lengths; opened for
reading, the unfinished episode is simply not visible. zarr's local store writes
each file atomically, so a SIGKILL at any moment leaves every completed episode.
"""

from __future__ import annotations

import json
import os
import weakref
import zlib
from pathlib import Path

import numpy as np
import zarr
from zarr.storage import LocalStore

from dpkit.config import DpkitError, first_line
from dpkit.data.lock import acquire_write_lock

SCHEMA_VERSION = 1
JOURNAL = "dpkit-append.json"
IMAGE_CHUNK = 64
LOWDIM_CHUNK = 8192


def _atomic_write_json(path: Path, obj) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w") as f:
        json.dump(obj, f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def check_key(name: str, where: str) -> None:
    """A name that can be a store key (``data/<key>`` or ``meta/<name>``): one path
    component that zarr does not reserve."""
    if (not isinstance(name, str) or not name or "/" in name or "\\" in name or "\x00" in name
            or name.startswith(".") or name.startswith("__") or name.lower() == "zarr.json"):
        raise DpkitError(f"{where}: {name!r} cannot be a store key (no '/', no leading '.' or '__', "
                         f"not empty, not 'zarr.json')")


def episode_checksum(arrays: dict[str, np.ndarray]) -> int:
    """CRC32 over an episode's arrays in key order (detects silent corruption)."""
    crc = 0
    for key in sorted(arrays):
        crc = zlib.crc32(np.ascontiguousarray(arrays[key]).tobytes(), crc)
    return crc


class EpisodeStore:
    """A zarr episode store. Use :meth:`create` or :meth:`open`."""

    def __init__(self, path: Path, group: zarr.Group, writable: bool):
        self.path = path
        self.group = group
        self.writable = writable
        self._committed: tuple[int, int] | None = None   # (steps, episodes) when a journal hides a tail
        self._ends = np.asarray(group["meta/episode_ends"][:], dtype=np.int64)
        self._unlock = None     # a weakref.finalize releasing the write lock (writers only)

    def _hold_lock(self, release) -> None:
        self._unlock = weakref.finalize(self, release)     # also at exit, on Ctrl-C and exceptions

    def close(self) -> None:
        """Release the write lock (a writer); reading stays possible."""
        if self._unlock is not None:
            self._unlock()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # ------------------------------------------------------------ open/create
    @classmethod
    def create(cls, path: str | Path, attrs: dict, overwrite: bool = False, lock: bool = False) -> "EpisodeStore":
        """A new store. With ``lock`` the directory is claimed atomically (a second creator
        gets "already exists") and this process holds the write lock (see :meth:`open`)."""
        path = Path(path)
        if path.exists() and not overwrite:
            raise DpkitError(f"store already exists: {path}")
        if lock and not overwrite:
            try:
                path.mkdir(parents=True)
            except FileExistsError:
                raise DpkitError(f"store already exists: {path}") from None
        group = zarr.open_group(LocalStore(path), mode="w", zarr_format=3)
        release = acquire_write_lock(path) if lock else None
        group.attrs.update({"schema_version": SCHEMA_VERSION, "format": "dpkit-episodes", **attrs})
        group.create_group("data")
        meta = group.create_group("meta")
        meta.create_array("episode_ends", shape=(0,), chunks=(LOWDIM_CHUNK,), dtype="int64")
        meta.create_array("episode_crc", shape=(0,), chunks=(LOWDIM_CHUNK,), dtype="int64")
        store = cls(path, group, writable=True)
        if release is not None:
            store._hold_lock(release)
        return store

    @classmethod
    def open(cls, path: str | Path, mode: str = "r", verify: bool = False) -> "EpisodeStore":
        """Open and validate a store. ``mode`` is "r" or "a" (append). Appending takes the
        store's write lock (``.dpkit-write.lock``) before anything is read or rolled back; a
        second writer is refused in one line. ``close()`` (or the end of the process)
        releases it."""
        path = Path(path)
        if not (path / "zarr.json").is_file():
            raise DpkitError(f"not a dpkit store (no zarr.json): {path}")
        release = acquire_write_lock(path) if mode != "r" else None
        try:
            return cls._open(path, mode, verify, release)
        except BaseException:
            if release is not None:
                release()
            raise

    @classmethod
    def _open(cls, path: Path, mode: str, verify: bool, release) -> "EpisodeStore":
        try:
            group = zarr.open_group(LocalStore(path, read_only=(mode == "r")), mode="r" if mode == "r" else "r+")
            attrs = dict(group.attrs)
        except Exception as exc:  # zarr raises many types for broken metadata
            raise DpkitError(f"cannot read store {path}: {type(exc).__name__}: {first_line(exc)}") from None
        version = attrs.get("schema_version")
        if version != SCHEMA_VERSION:
            raise DpkitError(f"store {path} has schema version {version!r}; this dpkit reads version {SCHEMA_VERSION}")
        try:
            store = cls(path, group, writable=(mode != "r"))
            if release is not None:
                store._hold_lock(release)
            store._apply_journal(mode)
            store.validate(verify=verify)
        except DpkitError:
            raise
        except KeyError as exc:
            raise DpkitError(f"store {path} lacks {exc}") from None
        except Exception as exc:  # broken metadata or chunks: zarr/json/codec errors
            raise DpkitError(f"cannot read store {path}: {type(exc).__name__}: {first_line(exc)}") from None
        return store

    def _apply_journal(self, mode: str) -> None:
        journal = self.path / JOURNAL
        if not journal.exists():
            return
        try:
            old = json.loads(journal.read_text())
            steps, episodes = int(old["steps"]), int(old["episodes"])
        except (ValueError, KeyError, TypeError):
            raise DpkitError(f"store {self.path}: unreadable append journal {JOURNAL}") from None
        if mode == "r":
            self._committed = (steps, episodes)
            self._ends = self._ends[:episodes]
        else:
            self._rollback(steps, episodes)

    # ------------------------------------------------------------ properties
    @property
    def attrs(self) -> dict:
        return dict(self.group.attrs)

    @property
    def episode_ends(self) -> np.ndarray:
        return self._ends

    @property
    def n_episodes(self) -> int:
        return int(len(self._ends))

    @property
    def n_steps(self) -> int:
        return int(self._ends[-1]) if len(self._ends) else 0

    @property
    def keys(self) -> list[str]:
        return sorted(self.group["data"].array_keys())

    @property
    def meta_keys(self) -> list[str]:
        return sorted(k for k in self.group["meta"].array_keys() if k not in ("episode_ends",))

    def array(self, key: str) -> zarr.Array:
        if key not in self.group["data"]:
            raise DpkitError(f"store {self.path} has no data/{key} (it has: {', '.join(self.keys)})")
        return self.group["data"][key]

    def meta(self, name: str) -> np.ndarray:
        arr = self.group["meta"][name]
        try:
            return np.asarray(arr[: self.n_episodes])
        except Exception as exc:  # a corrupted chunk: codec errors of many types
            raise DpkitError(f"store {self.path}: cannot read meta/{name}: {first_line(exc)}") from None

    def episode_seeds(self) -> list[int]:
        """Each episode's reset seed, in episode order (-1 where none was kept); [] when the
        store keeps none (an imported one). Evaluation episodes with one of these seeds start
        where a demonstration did (dpkit.eval.heldout)."""
        if "seed" not in self.meta_keys:
            return []
        return [int(s) for s in self.meta("seed")]

    def episode_slice(self, i: int) -> slice:
        if not 0 <= i < self.n_episodes:
            raise IndexError(f"episode {i} out of range (0..{self.n_episodes - 1})")
        start = int(self._ends[i - 1]) if i else 0
        return slice(start, int(self._ends[i]))

    def episode(self, i: int, keys: list[str] | None = None) -> dict[str, np.ndarray]:
        sl = self.episode_slice(i)
        return {k: np.asarray(self.array(k)[sl]) for k in (keys or self.keys)}

    def load(self, keys: list[str] | None = None) -> dict[str, np.ndarray]:
        """Whole arrays in memory (the committed part)."""
        n = self.n_steps
        return {k: np.asarray(self.array(k)[:n]) for k in (keys or self.keys)}

    def lengths(self) -> np.ndarray:
        return np.diff(np.concatenate([[0], self._ends]))

    # ------------------------------------------------------------ validation
    def validate(self, verify: bool = False) -> None:
        """Check shapes, episode ends and finiteness; with ``verify`` also the
        per-episode checksums of every array (images included)."""
        ends = self._ends
        where = f"store {self.path}"
        if ends.ndim != 1:
            raise DpkitError(f"{where}: meta/episode_ends must be 1-D")
        if len(ends):
            bad = np.nonzero(np.diff(np.concatenate([[0], ends])) <= 0)[0]
            if len(bad):
                raise DpkitError(f"{where}: meta/episode_ends not strictly increasing at index {int(bad[0])}")
        n = self.n_steps
        for key in self.keys:
            arr = self.group["data"][key]
            length = arr.shape[0]
            if self._committed is None and length != n:
                raise DpkitError(f"{where}: data/{key} has {length} rows but episode_ends says {n}")
            if length < n:
                raise DpkitError(f"{where}: data/{key} has {length} rows, fewer than the {n} committed")
            if np.issubdtype(arr.dtype, np.floating) and n > 0:
                try:
                    values = np.asarray(arr[:n])
                except Exception as exc:
                    raise DpkitError(f"{where}: cannot read data/{key}: {first_line(exc)}") from None
                finite = np.isfinite(values.reshape(len(values), -1)).all(axis=1)
                if not finite.all():
                    idx = int(np.nonzero(~finite)[0][0])
                    raise DpkitError(f"{where}: data/{key} has NaN/inf at index {idx}")
        for name in self.group["meta"].array_keys():
            if self.group["meta"][name].shape[0] < self.n_episodes:
                raise DpkitError(f"{where}: meta/{name} shorter than the number of episodes")
        if verify:
            crcs = self.meta("episode_crc")
            for i in range(self.n_episodes):
                self.check_episode(i, int(crcs[i]))

    def check_episode(self, i: int, crc: int, detail: str = " (corrupted data)") -> None:
        """One-line error when episode ``i`` cannot be read or its checksum is not ``crc``."""
        try:
            ep = self.episode(i)
        except Exception as exc:
            raise DpkitError(f"store {self.path}: cannot read episode {i}: {first_line(exc)}") from None
        if episode_checksum(ep) != crc:
            raise DpkitError(f"store {self.path}: episode {i} fails its checksum{detail}")

    # ------------------------------------------------------------ writing
    def append_episode(self, arrays: dict[str, np.ndarray], meta: dict[str, float] | None = None) -> int:
        """Append one episode atomically; returns its index."""
        if not self.writable:
            raise DpkitError(f"store {self.path} is open read-only")
        if not arrays:
            raise DpkitError("an episode needs at least one array")
        for key in arrays:
            check_key(key, f"store {self.path}: episode array")
        for name in (meta or {}):
            check_key(name, f"store {self.path}: episode meta")
            if name == "episode_ends":
                raise DpkitError(f"store {self.path}: episode meta '{name}' is the store's own")
        undeclared = [k for k in _declared_keys(self.attrs) if k not in arrays]
        if undeclared:
            raise DpkitError(f"store {self.path}: the episode lacks the declared key '{undeclared[0]}' "
                             f"(it has {', '.join(sorted(arrays))})")
        if any(np.ndim(v) == 0 for v in arrays.values()):
            raise DpkitError("an episode's arrays need a time axis (a scalar was given)")
        lengths = {len(v) for v in arrays.values()}
        if len(lengths) != 1 or 0 in lengths:
            raise DpkitError("an episode needs arrays of one common, non-zero length")
        T = lengths.pop()
        existing = set(self.keys)
        if existing and set(arrays) != existing:
            raise DpkitError(f"episode keys {sorted(arrays)} differ from the store's {sorted(existing)}")
        for key, value in arrays.items():
            value = np.asarray(value)
            if value.dtype.kind not in "biuf":          # text, complex, objects, dates: not data
                raise DpkitError(f"episode array {key} has dtype {value.dtype}; a store holds real numbers "
                                 f"(bool, int, uint, float)")
            if np.issubdtype(value.dtype, np.floating) and not np.all(np.isfinite(value)):
                raise DpkitError(f"episode array {key} contains NaN/inf")
        meta = dict(meta or {})
        meta["episode_crc"] = episode_checksum(arrays)
        steps, episodes = self.n_steps, self.n_episodes
        _atomic_write_json(self.path / JOURNAL, {"steps": steps, "episodes": episodes})
        data = self.group["data"]
        for key, value in arrays.items():
            value = np.asarray(value)
            if key not in data:
                chunk = IMAGE_CHUNK if value.ndim >= 3 else LOWDIM_CHUNK
                data.create_array(key, shape=(0, *value.shape[1:]), chunks=(chunk, *value.shape[1:]),
                                  dtype=value.dtype)
            arr = data[key]
            if arr.shape[1:] != value.shape[1:] or arr.dtype != value.dtype:
                self._rollback(steps, episodes)
                raise DpkitError(f"data/{key}: episode has shape {value.shape[1:]} {value.dtype}, "
                                 f"store has {arr.shape[1:]} {arr.dtype}")
            arr.resize((steps + T, *arr.shape[1:]))
            arr[steps:steps + T] = value
        mgroup = self.group["meta"]
        for name in mgroup.array_keys():        # meta the caller did not give: -1 / NaN
            if name not in meta and name != "episode_ends":
                meta[name] = float("nan") if np.issubdtype(mgroup[name].dtype, np.floating) else -1
        for name, value in meta.items():
            if name not in mgroup:
                mgroup.create_array(name, shape=(episodes,), chunks=(LOWDIM_CHUNK,),
                                    dtype="float64" if isinstance(value, float) else "int64")
            marr = mgroup[name]
            marr.resize((episodes + 1,))
            marr[episodes] = value
        ends = mgroup["episode_ends"]
        ends.resize((episodes + 1,))
        ends[episodes] = steps + T
        (self.path / JOURNAL).unlink()
        self._ends = np.append(self._ends, steps + T)
        return episodes

    def update_attrs(self, **attrs) -> None:
        self.group.attrs.update(attrs)

    def _rollback(self, steps: int, episodes: int) -> None:
        """Undo an interrupted append: cut every array back to the old lengths."""
        for key in self.group["data"].array_keys():
            arr = self.group["data"][key]
            if arr.shape[0] > steps:
                arr.resize((steps, *arr.shape[1:]))
        for name in self.group["meta"].array_keys():
            arr = self.group["meta"][name]
            if arr.shape[0] > episodes:
                arr.resize((episodes,))
        self._ends = np.asarray(self.group["meta/episode_ends"][:], dtype=np.int64)
        journal = self.path / JOURNAL
        if journal.exists():
            journal.unlink()


def _declared_keys(attrs: dict) -> list[str]:
    """The data keys a store's attributes declare (``observation_keys``, ``action_key``)."""
    obs = attrs.get("observation_keys")
    if not isinstance(obs, dict):
        return []
    keys = [k for group in ("lowdim", "image") for k in (obs.get(group) or []) if isinstance(k, str)]
    action = attrs.get("action_key", "action")
    return keys + ([action] if isinstance(action, str) and action else [])


def read_attrs(path: str | Path) -> dict:
    """A store's attributes without opening (validating) its arrays; {} where there is no
    readable store (opening it later gives the proper error)."""
    try:
        doc = json.loads((Path(path) / "zarr.json").read_text())
    except (OSError, ValueError):
        return {}
    attrs = doc.get("attributes") if isinstance(doc, dict) else None
    return dict(attrs) if isinstance(attrs, dict) else {}
