"""A cheap integrity check of a store before training (``dpkit train``): missing chunk
files and per-episode checksums (docs/store-schema.md)."""

from __future__ import annotations

import zlib

import numpy as np

from dpkit.config import DpkitError, first_line


def check_before_training(store, loaded: dict[str, np.ndarray] | None = None) -> None:
    """A cheap integrity check for every training start (``dpkit train``).

    1. Every chunk file the committed rows need is present (a directory listing; zarr
       reads a missing chunk as zeros). Where one is missing, the episodes it covers
       are checked against ``meta/episode_crc`` (a chunk that was never written
       because it was all fill value passes; a deleted one fails).
    2. Every episode's CRC is recomputed from the arrays already in memory
       (``loaded``, as read by ``store.load``) plus the other low-dim arrays (read here);
       only when an unread array is an image array (3+ dims, not used by the policy)
       does this step leave it out and skip the CRC (step 1 still covers it).
    """
    where = f"store {store.path}"
    loaded = dict(loaded or {})
    n, ends = store.n_steps, store._ends
    has_crc = "episode_crc" in store.meta_keys
    crcs = store.meta("episode_crc") if has_crc else None
    suspect: dict[int, str] = {}
    for key in store.keys:
        missing = _missing_chunks(store, key, n)
        for lo, hi, name in missing:
            first = int(np.searchsorted(ends, lo, side="right"))
            last = int(np.searchsorted(ends, hi - 1, side="right"))
            for e in range(first, min(last, store.n_episodes - 1) + 1):
                suspect.setdefault(e, f"data/{key} chunk {name} is missing")
    if suspect and not has_crc:
        e, why = next(iter(sorted(suspect.items())))
        raise DpkitError(f"{where}: {why} (episode {e}; the store has no checksums to tell zeros from loss)")
    for e, why in sorted(suspect.items()):
        store.check_episode(e, int(crcs[e]), f": {why}; restore or re-record the store")
    if not has_crc:
        return
    for key in store.keys:
        if key not in loaded:
            arr = store.group["data"][key]
            if arr.ndim >= 3:
                return      # an unused image array: reading it would cost more than training start should
            try:
                loaded[key] = np.asarray(arr[:n])
            except Exception as exc:
                raise DpkitError(f"{where}: cannot read data/{key}: {first_line(exc)}") from None
    start = 0
    for e, end in enumerate(ends.tolist()):
        crc = 0
        for key in sorted(loaded):
            crc = zlib.crc32(np.ascontiguousarray(loaded[key][start:end]).data, crc)
        if crc != int(crcs[e]):
            raise DpkitError(f"{where}: episode {e} fails its checksum (corrupted data); "
                             f"restore or re-record the store")
        start = end

def _missing_chunks(store, key: str, n: int) -> list[tuple[int, int, str]]:
    """(first row, end row, chunk name) of each chunk of ``data/key`` that rows ``:n``
    need and that has no file (zarr v3 default chunk keys, whole rows per chunk)."""
    arr = store.group["data"][key]
    if n == 0:
        return []
    rows = arr.chunks[0]
    enc = getattr(arr.metadata, "chunk_key_encoding", None)
    if (tuple(arr.chunks[1:]) != tuple(arr.shape[1:]) or getattr(enc, "separator", "/") != "/"
            or getattr(enc, "name", "default") != "default"):
        return []           # a layout this check does not know: the CRC step still runs
    folder = store.path / "data" / key / "c"
    tail = ("0",) * (arr.ndim - 1)
    out = []
    for i in range((n + rows - 1) // rows):
        name = "/".join(("c", str(i)) + tail)
        if not folder.joinpath(str(i), *tail).is_file():
            out.append((i * rows, min((i + 1) * rows, n), name))
    return out
