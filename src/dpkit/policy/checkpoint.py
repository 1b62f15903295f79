"""Checkpoints: safetensors for tensors + JSON for everything else. Never pickle.

A policy checkpoint is a directory holding ``policy.safetensors`` (the weights used
for inference, i.e. the EMA weights of a training run) and ``policy.json`` (config,
normaliser statistics, env config, dataset fingerprint, git commit, step, losses).
A directory is written under a temporary name and renamed into place, so a
reader never sees half a checkpoint.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import zlib
from pathlib import Path

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from dpkit.config import DpkitError, first_line

POLICY_SCHEMA = 2
READABLE_SCHEMAS = (1, 2)
WEIGHTS = "policy.safetensors"
META = "policy.json"


def git_commit() -> str | None:
    try:
        root = Path(__file__).resolve().parents[3]
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True, timeout=5)
        if out.returncode == 0:
            dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                                   capture_output=True, text=True, timeout=5).stdout.strip()
            return out.stdout.strip() + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        pass
    return None


def write_dir_atomically(final: Path, files: dict[str, object]) -> Path:
    """Write ``{name: dict of tensors | bytes | JSON-able}`` into directory ``final`` atomically."""
    final = Path(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = final.with_name(f".{final.name}.tmp-{os.getpid()}")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    for name, content in files.items():
        if name.endswith(".safetensors"):
            tensors = {k: v.detach().contiguous().cpu() for k, v in content.items()}
            save_file(tensors, str(tmp / name))
        elif isinstance(content, bytes):          # a serialised graph (dpkit.engines)
            (tmp / name).write_bytes(content)
        else:
            (tmp / name).write_text(json.dumps(content, indent=1))
    if final.exists():
        old = final.with_name(f".{final.name}.old-{os.getpid()}")
        os.replace(final, old)
        os.replace(tmp, final)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(tmp, final)
    return final


def weights_crc(tensors: dict[str, torch.Tensor]) -> int:
    """CRC32 over every tensor's name, dtype, shape and bytes, in name order: policy.json
    keeps it (``weights_crc32``), so a flipped bit in the weights is found on loading."""
    crc = 0
    for key in sorted(tensors):
        t = tensors[key].detach().cpu().contiguous()
        crc = zlib.crc32(f"{key}|{t.dtype}|{tuple(t.shape)}".encode(), crc)
        crc = zlib.crc32(t.reshape(-1).view(torch.uint8).numpy(), crc)
    return crc


def save_policy(path: str | Path, state_dict: dict[str, torch.Tensor], meta: dict) -> Path:
    meta = {"format": "dpkit-policy", "schema_version": POLICY_SCHEMA, **meta,
            "weights_crc32": weights_crc(state_dict)}
    return write_dir_atomically(Path(path), {WEIGHTS: state_dict, META: meta})


def resolve(path: str | Path) -> Path:
    """A policy directory from a path: the directory itself, or a training run's
    ``policy/`` (its best/final weights)."""
    p = Path(path)
    if (p / META).is_file():
        return p
    if (p / "policy" / META).is_file():
        return p / "policy"
    raise DpkitError(f"no policy checkpoint at {path} (expected {META})")


def read_meta(path: str | Path) -> dict:
    p = resolve(path)
    try:
        meta = json.loads((p / META).read_text())
    except (OSError, ValueError) as exc:
        raise DpkitError(f"cannot read {p / META}: {exc}") from None
    if not isinstance(meta, dict):
        raise DpkitError(f"cannot read {p / META}: a JSON object was expected, it holds a {type(meta).__name__}")
    version = meta.get("schema_version")
    if meta.get("format") != "dpkit-policy" or version not in READABLE_SCHEMAS:
        raise DpkitError(f"checkpoint {p} has schema version {version!r} (format {meta.get('format')!r}); "
                         f"this dpkit reads dpkit-policy versions {', '.join(map(str, READABLE_SCHEMAS))}")
    return upgrade_meta(meta)


def upgrade_meta(meta: dict) -> dict:
    """A version-1 checkpoint's JSON in the version-2 layout.

    Version 1 kept how a policy samples in two places: ``sampler`` and ``default_steps``
    beside the config (they won over ``policy_config.diffusion``), consistency students
    as their own ``kind`` with ``sigma_data`` at the top. Version 2 keeps all of it in
    ``policy_config.diffusion`` (sampler, inference_steps, sigma_data), and every
    diffusion policy, teacher or student, has kind ``diffusion``. An adaptive
    checkpoint's copies of its base's values are dropped (its steps are its own
    ``adaptive`` config)."""
    if meta.get("schema_version") != 1:
        return meta
    meta = dict(meta)
    sampler, steps, sigma = meta.pop("sampler", None), meta.pop("default_steps", None), meta.pop("sigma_data", None)
    if meta.get("kind") == "consistency":
        meta["kind"], sampler = "diffusion", "consistency"
    if meta.get("kind", "diffusion") == "diffusion" and "policy_config" in meta:
        cfg = dict(meta["policy_config"])
        diffusion = dict(cfg.get("diffusion") or {})
        for key, value in (("sampler", sampler), ("inference_steps", steps), ("sigma_data", sigma)):
            if value is not None:
                diffusion[key] = value
        meta["policy_config"] = {**cfg, "diffusion": diffusion}
    meta["schema_version"] = POLICY_SCHEMA
    meta["upgraded_from_schema"] = 1
    return meta


def sampling_of(meta: dict) -> tuple[str | None, int | None]:
    """(sampler, default steps) of a checkpoint's JSON (as :func:`read_meta` returns it):
    its config's; an adaptive policy's steps are its own ``base_steps``."""
    diffusion = (meta.get("policy_config") or {}).get("diffusion") or {}
    steps = diffusion.get("inference_steps")
    if meta.get("kind") == "adaptive":
        steps = (meta.get("adaptive") or {}).get("base_steps", steps)
    return diffusion.get("sampler"), steps


def read_weights(path: str | Path, file: str = WEIGHTS) -> dict[str, torch.Tensor]:
    p = resolve(path) if file == WEIGHTS else Path(path)
    f = p / file
    if not f.is_file():
        raise DpkitError(f"checkpoint {p} lacks {file}")
    try:
        return load_file(str(f))
    except (SafetensorError, OSError, ValueError, RuntimeError) as exc:
        raise DpkitError(f"cannot read {f} (truncated or corrupted safetensors?): {first_line(exc)}") from None


def nonfinite_key(tensors: dict[str, torch.Tensor]) -> str | None:
    """The name of the first floating-point tensor holding NaN or inf, or None."""
    for key, tensor in tensors.items():
        if tensor.is_floating_point() and not bool(torch.isfinite(tensor).all()):
            return key
    return None


def size_mb(path: str | Path) -> float:
    p = resolve(path)
    return sum(f.stat().st_size for f in p.iterdir() if f.is_file()) / 1e6
