"""One writer at a time per store: ``STORE/.dpkit-write.lock`` (pid, host, start time),
created with O_EXCL; a stale lock (its pid gone on this host) is taken over with a note
(docs/store-schema.md)."""

from __future__ import annotations

import json
import os
import socket
import sys
import time
from pathlib import Path

from dpkit.config import DpkitError

LOCK = ".dpkit-write.lock"          # held by the one process appending (pid, host, start time)
_HELD: dict[str, int] = {}          # lock file -> open writers in this process


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:         # alive, another user's
        return True
    except (OverflowError, ValueError):
        return False
    return True


def _read_lock(lock: Path) -> dict | None:
    try:
        info = json.loads(lock.read_text())
        return info if isinstance(info, dict) and isinstance(info.get("pid"), int) else None
    except (OSError, ValueError):
        return None


def _lock_owner(info: dict | None) -> str:
    if info is None:
        return "another process (unreadable lock)"
    return f"pid {info['pid']} on {info.get('host', '?')}, since {info.get('started', '?')}"


def acquire_write_lock(path: Path):
    """Take ``path/.dpkit-write.lock`` (created with O_EXCL) for this process; returns a
    function that releases it. Another live writer: one-line DpkitError naming its pid. A
    lock whose pid is gone on this host is stale and taken over with a note on stderr.
    Re-entrant within one process (it is one writer)."""
    lock = Path(path) / LOCK
    key = os.path.abspath(lock)
    me = {"pid": os.getpid(), "host": socket.gethostname(),
          "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "argv": " ".join(sys.argv)[:200]}
    for _ in range(5):
        if _HELD.get(key):
            info = _read_lock(lock)
            if info and info["pid"] == me["pid"] and info.get("host") == me["host"]:
                _HELD[key] += 1
                break
            _HELD.pop(key, None)    # the file went away (or was replaced): take it afresh
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            info = _read_lock(lock)
            if info is None:
                try:                # being written right now, or garbage left by a crash
                    age = time.time() - lock.stat().st_mtime
                except FileNotFoundError:
                    continue
                if age < 10:
                    time.sleep(0.2)
                    info = _read_lock(lock)
                    if info is None:
                        raise DpkitError(f"store {path} is being written by {_lock_owner(None)}; "
                                         f"if no dpkit writes it, remove {lock}") from None
            if info is not None and info.get("host") != me["host"]:
                raise DpkitError(f"store {path} is being written by {_lock_owner(info)}; "
                                 f"if that writer is gone, remove {lock}") from None
            if info is not None and info["pid"] == me["pid"]:
                _HELD[key] = 0      # ours (same pid): adopt it
                continue
            if info is not None and _pid_alive(info["pid"]):
                raise DpkitError(f"store {path} is being written by another writer, {_lock_owner(info)}; "
                                 f"wait for it to finish or use another --out") from None
            # stale: move it aside atomically (only one taker wins), then look again
            aside = lock.with_name(f"{LOCK}.stale-{os.getpid()}")
            try:
                os.replace(lock, aside)
            except FileNotFoundError:
                continue
            moved = _read_lock(aside)
            if moved is not None and moved != info:      # we moved a fresh lock: put it back
                try:
                    os.link(aside, lock)
                except OSError:
                    pass
                aside.unlink(missing_ok=True)
                continue
            aside.unlink(missing_ok=True)
            print(f"note: store {path}: took over the stale write lock of {_lock_owner(info)} "
                  f"(that process is gone)", file=sys.stderr)
            continue
        with os.fdopen(fd, "w") as f:
            json.dump(me, f)
            f.flush()
            os.fsync(f.fileno())
        _HELD[key] = 1
        break
    else:
        raise DpkitError(f"store {path}: cannot take the write lock {lock}")
    done = []

    def release() -> None:          # once only
        if not done:
            done.append(True)
            _release_write_lock(key, me["pid"])
    return release


def _release_write_lock(key: str, pid: int) -> None:
    if os.getpid() != pid:          # a forked child: the lock is its parent's
        return
    n = _HELD.get(key, 0) - 1
    if n > 0:
        _HELD[key] = n
        return
    _HELD.pop(key, None)
    info = _read_lock(Path(key))
    if info is not None and info["pid"] == pid and info.get("host") == socket.gethostname():
        try:
            os.unlink(key)
        except OSError:
            pass
