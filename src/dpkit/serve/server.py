"""``dpkit serve``: one policy checkpoint behind a ZeroMQ socket (docs/policy-server.md).

The server binds a ROUTER socket and answers one request at a time, each to the peer
that sent it: a peer that leaves before its reply is simply not answered (the reply is
dropped), so it cannot wedge the server. The server keeps no state between
requests: a request carries everything the policy needs, the noise included (integer
seeds or torch generator states), so any number of clients may share it. Every bad
request gets an error reply; the server goes on serving.
"""

from __future__ import annotations

import copy
import hashlib
import threading
from pathlib import Path


from dpkit.factory import checkpoint_fingerprint, load_policy
from dpkit.policy.base import Policy
from dpkit.policy.checkpoint import read_meta, resolve, size_mb
from dpkit.serve.adapter import KNOWN_TYPES, LOWDIM_DTYPES, PolicyServer  # noqa: F401 - the server's home before
from dpkit.serve.protocol import DEFAULT_PORT, MAX_BATCH, MAX_BYTES, PROTOCOL


def obs_shapes(policy: Policy, meta: dict) -> dict[str, list[int] | None]:
    """Per observation key, the shape of one step of it (after batch and history), where
    the checkpoint tells it; None where it does not (only the rank is checked then)."""
    pc = meta.get("policy_config") or {}
    generic = bool(pc.get("lowdim_inputs") or pc.get("image_inputs"))
    norm = meta.get("normalizer") or {}
    out: dict[str, list[int] | None] = {}
    for key in policy.obs_keys:
        if key in policy.image_keys:
            size = (meta.get("gym") or {}).get("image_size") if generic else \
                [(meta.get("env_config") or {}).get("image_size")] * 2
            out[key] = [int(size[0]), int(size[1]), 3] if size and all(size) else None
        else:
            n = len((norm.get(key) or {}).get("min") or [])
            if key == "cube_pose" and pc.get("cube_yaw_features", True) and n == 4:
                n = 3                   # (x, y, yaw) in, (x, y, sin 4 yaw, cos 4 yaw) to the network
            out[key] = [n] if n else None
    return out


def served_fingerprint(path: Path, meta: dict, sampler: str = "") -> str:
    """The checkpoint's fingerprint (as ``dpkit eval`` keys resume on it); with a sampler
    that replaces the checkpoint's, a fingerprint of both."""
    fp = checkpoint_fingerprint(path, meta)
    return hashlib.sha256(f"{fp}:sampler={sampler}".encode()).hexdigest()[:16] if sampler else fp


def describe(path: str | Path, policy: Policy, meta: dict, sampler: str = "") -> dict:
    """The ``policy`` object of a hello reply: the interface, the expected observations
    and the checkpoint's JSON (with the served sampler in its config)."""
    path = resolve(path)
    meta = copy.deepcopy(meta)
    diffusion = (meta.get("policy_config") or {}).get("diffusion")
    if sampler and isinstance(diffusion, dict):
        diffusion["sampler"] = sampler
    return {"n_obs_steps": int(policy.n_obs_steps), "horizon": int(policy.horizon),
            "n_action_steps": int(policy.n_action_steps), "action_dim": int(policy.action_dim),
            "default_steps": int(policy.default_steps), "obs_keys": list(policy.obs_keys),
            "image_keys": list(policy.image_keys), "obs_shapes": obs_shapes(policy, meta),
            "kind": meta.get("kind", "diffusion"), "sampler": sampler or getattr(policy, "sampler", None),
            "checkpoint": str(path), "checkpoint_fingerprint": served_fingerprint(path, meta, sampler),
            "checkpoint_mb": size_mb(path), "meta": meta}


def serve(ckpt: str, host: str = "127.0.0.1", port: int = DEFAULT_PORT, sampler: str = "", threads: int = 0,
          max_batch: int = MAX_BATCH, max_bytes: int = MAX_BYTES, announce=print,
          stop: threading.Event | None = None, device: str = "auto", gather: int = 1,
          gather_ms: float = 0.0, ready=None, precision: str = "fp32", engine: str = "eager",
          samples: int = 1) -> None:
    """Load the checkpoint at ``ckpt`` (its network on ``device``) and serve it until ``stop``
    is set or Ctrl-C; ``announce(line)`` is told the address once the socket is bound (and
    ``ready(server)``, where given, gets the server). ``gather``/``gather_ms``: up to that many
    waiting predict requests in one policy call (:class:`~dpkit.serve.adapter.PolicyServer`)."""
    if threads:
        import torch
        torch.set_num_threads(int(threads))
    path = resolve(ckpt)
    meta = read_meta(path)
    from dpkit.policy.base import place
    policy = place(load_policy(path, sampler=sampler), device, precision, engine, samples)
    server = PolicyServer(policy, describe(path, policy, meta, sampler), host, port, max_batch, max_bytes,
                          gather, gather_ms)
    try:
        announce(f"serving {ckpt} on {server.address} (protocol {PROTOCOL})")
        if ready is not None:
            ready(server)
        server.serve_forever(stop)
    finally:
        server.close()
