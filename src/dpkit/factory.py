"""Loading any dpkit policy checkpoint: the one loader, one floor above ``policy/``,
``distill/`` and ``adapt/``.

The packages below never import this module; it dispatches on the checkpoint's
recorded ``kind``: a diffusion policy (a teacher or any distilled student: how it
samples is in its config) is built by :mod:`dpkit.policy`; an adaptive policy's
base (and prober) are loaded here first and handed to :mod:`dpkit.adapt`; an exported
chunk graph (``kind: onnx``) is run by :mod:`dpkit.engines.onnx`.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from dpkit.config import DpkitError
from dpkit.policy.base import Policy
from dpkit.policy.checkpoint import read_meta, resolve
from dpkit.policy.diffusion_policy import load_diffusion_policy


def load_policy(path: str | Path, sampler: str = "") -> Policy:
    """The policy saved at ``path`` (a policy directory or a training run).

    ``sampler`` (a name of :mod:`dpkit.policy.samplers`) replaces the sampler the
    checkpoint's config names; for an adaptive policy, its base policy's."""
    meta = read_meta(path)
    kind = meta.get("kind", "diffusion")
    if kind == "adaptive":
        from dpkit.adapt.run import load_adaptive
        base = load_policy(meta["base"], sampler=sampler)
        prober = load_policy(meta["prober"]) if meta.get("prober") else None
        return load_adaptive(resolve(path), meta, base, prober)
    if kind in ("diffusion", "consistency"):
        return load_diffusion_policy(path, sampler=sampler, meta=meta)
    if kind == "onnx":
        if sampler:
            raise DpkitError(f"checkpoint {path} is an exported graph: its sampler is fixed at export "
                             f"(dpkit export-policy --sampler)")
        from dpkit.engines.onnx import load_onnx_policy
        return load_onnx_policy(path, meta=meta)
    raise DpkitError(f"checkpoint {path}: unknown policy kind '{kind}'")


def checkpoint_fingerprint(path: str | Path, meta: dict | None = None) -> str:
    """Identifies a checkpoint by its content (every file of its folder, names and bytes;
    an adaptive policy's base too), not by its folder name."""
    h = hashlib.sha256()
    folder = Path(path)
    for f in sorted(x for x in folder.rglob("*") if x.is_file()):
        h.update(f.relative_to(folder).as_posix().encode() + b"\0")
        with open(f, "rb") as fh:
            for chunk in iter(lambda: fh.read(1 << 20), b""):
                h.update(chunk)
    for ref in ("base", "prober"):
        other = (meta or {}).get(ref)
        if other and Path(other).is_dir() and Path(other).resolve() != folder.resolve():
            h.update(f"{ref}:{checkpoint_fingerprint(other)}".encode())
    return h.hexdigest()[:16]
