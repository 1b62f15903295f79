"""Outputs are owned: what dpkit writes, dpkit marks, and only that it replaces.

Every output folder a command writes carries ``OUT/.dpkit-output.json``
(``{"kind": ..., "created": ISO time, "dpkit": version}``); a zarr store that dpkit
wrote is recognised by its own ``zarr.json`` (attribute ``format``) and counts as kind
``"store"``. :func:`prepare_output` is the one door to an output folder:

- an existing, non-empty output is refused unless ``overwrite`` is given;
- with ``overwrite`` it is removed only if dpkit wrote it as the same kind, and never
  when it is the current directory (or one above it), ``/`` or the home directory;
- an output that overlaps an input (the same path, inside it or holding it) is
  refused, with or without ``overwrite``.
"""

from __future__ import annotations

import datetime
import json
import os
import shutil
from pathlib import Path

from dpkit import __version__
from dpkit.config import DpkitError

MARKER = ".dpkit-output.json"
KINDS = ("train", "distill", "adapt", "eval", "score", "report", "import", "export", "filter", "store")
STORE_FORMAT = "dpkit-episodes"


def _real(path: str | Path) -> Path:
    return Path(os.path.abspath(os.path.expanduser(str(path)))).resolve()


def output_kind(path: str | Path) -> str | None:
    """The kind of dpkit output at ``path`` (its marker, or "store" for a dpkit zarr
    store); None when dpkit did not write it."""
    path = Path(path)
    try:
        marker = json.loads((path / MARKER).read_text())
        if isinstance(marker, dict) and marker.get("kind") in KINDS:
            return marker["kind"]
    except (OSError, ValueError):
        pass
    try:
        doc = json.loads((path / "zarr.json").read_text())
        if isinstance(doc, dict) and (doc.get("attributes") or {}).get("format") == STORE_FORMAT:
            return "store"
    except (OSError, ValueError, AttributeError):
        pass
    return None


def write_marker(path: str | Path, kind: str) -> Path:
    """Write ``path``/.dpkit-output.json (the folder must exist)."""
    if kind not in KINDS:
        raise ValueError(f"unknown output kind {kind!r}")
    marker = Path(path) / MARKER
    created = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    marker.write_text(json.dumps({"kind": kind, "created": created, "dpkit": __version__}, indent=1))
    return marker


def overlaps(a: str | Path, b: str | Path) -> bool:
    """Whether two paths are the same, or one lies inside the other (links resolved)."""
    ra, rb = _real(a), _real(b)
    return ra == rb or ra in rb.parents or rb in ra.parents


def check_inputs(path: str | Path, inputs=()) -> None:
    """Refuse an output that overlaps one of ``inputs`` (empty entries are ignored)."""
    for inp in inputs or ():
        if inp in (None, "") or not overlaps(path, inp):
            continue
        ro, ri = _real(path), _real(inp)
        how = "is" if ro == ri else ("is inside" if ri in ro.parents else "holds")
        raise DpkitError(f"the output {path} {how} the input {inp}: source and output may not overlap "
                         f"(choose another --out)")


def _protected(real: Path) -> str:
    cwd, home = _real(Path.cwd()), _real(Path.home())
    if real == Path(real.anchor):
        return "the root directory"
    if real == cwd or real in cwd.parents:
        return "the current directory" if real == cwd else "a parent of the current directory"
    if real == home or real in home.parents:
        return "the home directory" if real == home else "a parent of the home directory"
    return ""


def _is_empty_dir(path: Path) -> bool:
    return path.is_dir() and not path.is_symlink() and not any(path.iterdir())


def check_output(path: str | Path, kind: str, overwrite: bool, inputs=()) -> bool:
    """Refuse what :func:`prepare_output` must not do; True when ``path`` holds an
    earlier output of ``kind`` that ``overwrite`` lets it remove. Changes nothing."""
    if kind not in KINDS:
        raise ValueError(f"unknown output kind {kind!r}")
    path = Path(path)
    check_inputs(path, inputs)
    if not (path.exists() or path.is_symlink()) or _is_empty_dir(path):
        return False
    if not overwrite:
        raise DpkitError(f"the output {path} already exists; pass --overwrite to replace it "
                         f"(only a dpkit {kind} output is replaced)")
    where = _protected(_real(path))
    if where:
        raise DpkitError(f"--overwrite never removes {where}: {path}; choose another --out")
    if path.is_symlink() or not path.is_dir():
        raise DpkitError(f"--overwrite replaces only a folder that dpkit wrote; {path} is "
                         f"{'a link' if path.is_symlink() else 'a file'}: remove it yourself or choose another --out")
    found = output_kind(path)
    if found != kind:
        what = f"a dpkit {found} output" if found else f"not one that dpkit wrote (no {MARKER})"
        raise DpkitError(f"--overwrite replaces only a dpkit {kind} output; {path} is {what}: "
                         f"remove it yourself or choose another --out")
    return True


def prepare_output(path: str | Path, kind: str, overwrite: bool = False, inputs=(), create: bool = True) -> Path:
    """Make ``path`` ready for a new output of ``kind`` (see the module's rules).

    With ``create`` (the default) the folder is made and marked; without it (a store,
    or a folder another library must create) ``path`` is left absent. ``kind="store"``
    writes no marker: the store's own ``zarr.json`` is its marker.
    """
    path = Path(path)
    if check_output(path, kind, overwrite, inputs):
        shutil.rmtree(path)
    if not create or kind == "store":
        if _is_empty_dir(path) and not _protected(_real(path)):
            path.rmdir()
        return path
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise DpkitError(f"cannot make the output directory {path}: {exc.strerror or exc}") from None
    write_marker(path, kind)
    return path
