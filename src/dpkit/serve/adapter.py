"""Serve any policy over dpkit's policy-server protocol (docs/policy-server.md), from any Python.

``dpkit serve`` uses this for dpkit checkpoints; another framework uses it to let ``dpkit eval
--remote`` evaluate its own policy (benchmarks/peer/lerobot_server.py does it for LeRobot). This
module needs only numpy, pyzmq and PyYAML: put dpkit's ``src/`` on ``PYTHONPATH`` (or ``pip
install --no-deps dpkit``) in the other venv. torch is optional: where it is installed, each
row's noise comes as a ``torch.Generator`` (and generator states can travel, so remote ==
in-process); without it, as a ``numpy.random.Generator`` seeded by the request's ``seeds``.

A policy here is any object with

- ``n_obs_steps``, ``horizon``, ``n_action_steps``, ``action_dim``, ``default_steps`` (ints),
  ``obs_keys`` and ``image_keys`` (sequences of observation names), and
- ``predict_chunk(obs, steps=None, generators=None) -> array (B, horizon, action_dim)``:
  ``obs[key]`` is (B, n_obs_steps, D) for a low-dim key, (B, n_obs_steps, H, W, 3) uint8 for a
  camera; ``generators`` is None or one generator per row; the actions are in the env's units.
  An optional ``last_info`` dict is sent back as the reply's ``info``.

and a description: :func:`description` builds one (what the hello reply tells the evaluator).
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np

from dpkit import __version__
from dpkit.config import DpkitError
from dpkit.serve.protocol import (DEFAULT_PORT, DTYPES, MAX_BATCH, MAX_BYTES, MAX_STEPS, PROTOCOL, ProtocolError,
                                  decode, encode, error_reply, generator_for, rng_state_bytes)

LOWDIM_DTYPES = ("float32", "float64", "int32", "int64")
KNOWN_TYPES = ("hello", "predict", "ping")


def description(policy, meta: dict, obs_shapes: dict | None = None, name: str = "", fingerprint: str = "",
                kind: str = "", sampler: str | None = None) -> dict:
    """The ``policy`` object of a hello reply for any policy (see the module's docstring).

    ``meta`` is what ``dpkit eval`` builds its env from: for the push-cube task at least
    ``env_config`` (the store's), ``action_mode`` and ``policy_config: {"obs": [groups]}``;
    ``fingerprint`` is what evaluation resume keys on (change it when the weights change)."""
    kind = kind or meta.get("kind", "external")
    meta = {**meta, "kind": kind}
    return {"n_obs_steps": int(policy.n_obs_steps), "horizon": int(policy.horizon),
            "n_action_steps": int(policy.n_action_steps), "action_dim": int(policy.action_dim),
            "default_steps": int(policy.default_steps), "obs_keys": list(policy.obs_keys),
            "image_keys": list(policy.image_keys), "obs_shapes": dict(obs_shapes or {}),
            "kind": kind, "sampler": sampler,
            "checkpoint": name, "checkpoint_fingerprint": fingerprint, "checkpoint_mb": None, "meta": meta}


class PolicyServer:
    """A policy on a ROUTER socket at ``tcp://host:port`` (port 0: a free one, see
    ``address``). ``serve_forever`` answers requests until ``stop`` is set (or Ctrl-C).

    ``gather`` > 1 answers up to that many waiting predict requests with one policy call:
    requests of the same steps and observation shapes are stacked along the batch (each
    row keeps its own noise, so a row's actions are the ones it would get alone, up to the
    float rounding of a larger batch) -- several clients (e.g. the env workers of one
    evaluation) then share one network, on a GPU one batched call instead of many small
    ones. ``gather_ms`` waits up to that long after the first request for the others."""

    def __init__(self, policy, description: dict, host: str = "127.0.0.1", port: int = DEFAULT_PORT,
                 max_batch: int = MAX_BATCH, max_bytes: int = MAX_BYTES, gather: int = 1, gather_ms: float = 0.0):
        import zmq
        self.policy = policy
        self.description = description
        self.max_batch = int(max_batch)
        self.max_bytes = int(max_bytes)
        self.gather = max(1, int(gather))
        self.gather_ms = max(0.0, float(gather_ms))
        self.state_bytes = rng_state_bytes()
        self.requests = 0
        self.errors = 0
        self.calls = 0                  # predict_chunk calls: fewer than predict requests where gathered
        self.gathered_rows: list[int] = []      # rows of each gathered (several-request) call
        self._ctx = zmq.Context()
        self.sock = self._ctx.socket(zmq.ROUTER)
        self.sock.setsockopt(zmq.LINGER, 0)
        # A frame above the limit is not even read: ZeroMQ drops that peer's connection (no
        # reply); frames within it that add up to more get a too_large error reply.
        self.sock.setsockopt(zmq.MAXMSGSIZE, self.max_bytes)
        self.sock.setsockopt(zmq.SNDTIMEO, 1000)
        try:
            self.sock.bind(f"tcp://{host}:{int(port) if port else '*'}")
        except zmq.ZMQError as exc:
            self.close()
            raise DpkitError(f"cannot serve on tcp://{host}:{port}: {exc}") from None
        self.address = self.sock.getsockopt_string(zmq.LAST_ENDPOINT)
        self.port = int(self.address.rsplit(":", 1)[1])

    # ------------------------------------------------------------ the loop
    def serve_forever(self, stop: threading.Event | None = None, poll_ms: int = 100) -> None:
        import zmq
        poller = zmq.Poller()
        poller.register(self.sock, zmq.POLLIN)
        while stop is None or not stop.is_set():
            if not poller.poll(poll_ms):
                continue
            for reply in self.handle_many(self._receive(poller)):
                if reply is None:
                    continue
                try:
                    self.sock.send_multipart(reply)
                except zmq.ZMQError:        # the peer is gone or not reading: its reply is dropped
                    pass

    def _receive(self, poller) -> list[list[bytes]]:
        """The requests waiting now (up to ``gather``), after up to ``gather_ms`` for more."""
        import zmq
        got: list[list[bytes]] = []
        deadline = time.perf_counter() + self.gather_ms / 1000.0
        while len(got) < self.gather:
            try:
                got.append(self.sock.recv_multipart(zmq.NOBLOCK))
                continue
            except zmq.Again:
                pass
            left_ms = (deadline - time.perf_counter()) * 1000.0
            if not got or left_ms <= 0 or not poller.poll(max(1, int(math.ceil(left_ms)))):
                break
        return got

    def close(self) -> None:
        self.sock.close(linger=0)
        self._ctx.term()

    # ------------------------------------------------------------ one request
    def handle(self, frames: list[bytes]) -> list[bytes] | None:
        """The reply frames (routing envelope first) to a request's frames as the ROUTER
        socket gives them: [peer id, (empty delimiter of a REQ peer), header, buffers...]."""
        parts = _split(frames)
        if parts is None:
            return None                 # nothing to answer
        envelope, body = parts
        return envelope + self.reply(body)

    def handle_many(self, batch: list[list[bytes]]) -> list[list[bytes] | None]:
        """The replies to several requests' frames, in order: valid predict requests of the
        same steps and observation shapes are answered by one policy call (at most
        ``max_batch`` rows); any other request, or a group whose call fails, one by one."""
        if len(batch) < 2:
            return [self.handle(f) for f in batch]
        replies: list[list[bytes] | None] = [None] * len(batch)
        groups: dict[tuple, list[tuple[int, dict]]] = {}
        for i, frames in enumerate(batch):
            job = self._job(frames)
            if job is None:
                replies[i] = self.handle(frames)
            else:
                groups.setdefault(job["key"], []).append((i, job))
        for jobs in groups.values():
            chunk: list[tuple[int, dict]] = []
            for item in jobs + [None]:
                if item is not None and sum(j["rows"] for _, j in chunk) + item[1]["rows"] <= self.max_batch:
                    chunk.append(item)
                    continue
                outs = self._predict_together([j for _, j in chunk]) if len(chunk) > 1 else None
                for n, (i, _) in enumerate(chunk):
                    replies[i] = outs[n] if outs is not None else self.handle(batch[i])
                chunk = [item] if item is not None else []
        return replies

    def _job(self, frames: list[bytes]) -> dict | None:
        """A valid predict request's parts (envelope, header, checked inputs), or None for
        anything else (answered alone, with its error where it has one)."""
        parts = _split(frames)
        if parts is None:
            return None
        envelope, body = parts
        try:
            header, arrays = self._decoded(body)
            self._check_protocol(header)
            if header.get("type") != "predict":
                return None
            obs, rows, steps, gens = self._request(header, arrays)
        except Exception:  # noqa: BLE001 - a bad request: its own error reply comes from handle()
            return None
        key = (steps, gens is None, type(gens[0]).__name__ if gens else "",
               tuple((k, str(a.dtype), a.shape[1:]) for k, a in sorted(obs.items())))
        return {"envelope": envelope, "header": header, "arrays": arrays, "obs": obs, "rows": rows,
                "steps": steps, "gens": gens, "key": key}

    def _call(self, obs: dict[str, np.ndarray], steps, gens):
        """The policy's actions for one call, and the call's wall-clock time in ms (``server_ms``)."""
        t0 = time.perf_counter()
        actions = self.policy.predict_chunk(obs, steps=steps, generators=gens)
        return actions, 1000.0 * (time.perf_counter() - t0)

    def _predict_together(self, jobs: list[dict]) -> list[list[bytes]] | None:
        """One policy call for several requests; their replies, or None when it fails."""
        obs = {k: np.concatenate([j["obs"][k] for j in jobs]) for k in jobs[0]["obs"]}
        gens = None if jobs[0]["gens"] is None else [g for j in jobs for g in j["gens"]]
        total = sum(j["rows"] for j in jobs)
        try:
            actions, server_ms = self._call(obs, jobs[0]["steps"], gens)
            actions = np.asarray(actions, dtype=np.float32)
        except Exception:  # noqa: BLE001 - answered one by one: each request gets its own error
            return None
        if actions.shape != (total, self.policy.horizon, self.policy.action_dim):
            return None
        self.calls += 1
        self.gathered_rows.append(total)
        info = getattr(self.policy, "last_info", {}) or {}
        replies, start = [], 0
        for j in jobs:
            stop = start + j["rows"]
            out = {"actions": actions[start:stop]}
            if "rng_state" in j["arrays"]:
                out["rng_state"] = np.stack([g.get_state().numpy() for g in j["gens"]])
            # per-row info (an adaptive policy's steps, criticality...) goes to its own rows
            part = {k: (v[start:stop] if isinstance(v, list) and len(v) == total else v) for k, v in info.items()}
            head = {"type": "predict", "info": part, "server_ms": server_ms, "ok": True, "protocol": PROTOCOL}
            if "id" in j["header"]:
                head["id"] = j["header"]["id"]
            self.requests += 1
            replies.append(j["envelope"] + encode(head, out))
            start = stop
        return replies

    def reply(self, body: list[bytes]) -> list[bytes]:
        """The reply to one request (header and buffers); never raises. A request's
        ``id`` (any JSON value) comes back in its reply, an error reply too."""
        self.requests += 1
        header: dict = {}
        try:
            header, arrays = self._decoded(body)
            self._check_protocol(header)
            kind = header.get("type")
            if kind == "hello":
                out, out_arrays = self._hello(), {}
            elif kind == "ping":
                out, out_arrays = {"type": "pong"}, {}
            elif kind == "predict":
                out, out_arrays = self._predict(header, arrays)
            else:
                raise ProtocolError("unknown_type", f"unknown message type {kind!r} (known: {', '.join(KNOWN_TYPES)})")
            out.update(ok=True, protocol=PROTOCOL)
            if "id" in header:
                out["id"] = header["id"]
            return encode(out, out_arrays)
        except ProtocolError as exc:
            code, text = exc.code, str(exc)
        except Exception as exc:  # noqa: BLE001 - a bug must not end the server: one line to the client
            code, text = "internal", f"{type(exc).__name__}: {exc}"
        self.errors += 1
        return error_reply(code, text, header.get("id") if isinstance(header, dict) else None)

    def _decoded(self, body: list[bytes]):
        """A request's (header, arrays), or a too_large error above ``max_bytes``."""
        size = sum(len(f) for f in body)
        if size > self.max_bytes:
            raise ProtocolError("too_large", f"message of {size} bytes is above the limit of {self.max_bytes}")
        return decode(body)

    @staticmethod
    def _check_protocol(header: dict) -> None:
        version = header.get("protocol")
        if version != PROTOCOL:
            raise ProtocolError("protocol", f"protocol version {version!r} is not served here (this server "
                                            f"speaks {PROTOCOL}, dpkit {__version__})")

    def _hello(self) -> dict:
        return {"type": "hello", "dpkit": __version__, "policy": self.description,
                "rng_state_bytes": self.state_bytes,
                "limits": {"max_batch": self.max_batch, "max_bytes": self.max_bytes, "max_steps": MAX_STEPS}}

    def _observations(self, arrays: dict[str, np.ndarray]) -> tuple[dict[str, np.ndarray], int]:
        """The policy's inputs of a request, checked: (obs batch, batch size)."""
        policy, shapes = self.policy, self.description.get("obs_shapes") or {}
        unknown = [k for k in arrays if k != "rng_state" and not k.startswith("obs.")]
        if unknown:
            raise ProtocolError("bad_request", f"unknown array '{unknown[0]}' (a predict request sends obs.KEY "
                                               f"and rng_state)")
        obs, batch = {}, None
        for key in policy.obs_keys:
            a = arrays.get(f"obs.{key}")
            if a is None:
                raise ProtocolError("bad_request", f"observation '{key}' is missing (the policy takes "
                                                   f"{', '.join(policy.obs_keys)})")
            image = key in policy.image_keys
            want = shapes.get(key)
            rank = 5 if image else 3
            allowed = ("uint8",) if image else LOWDIM_DTYPES
            dtype = next((d for d in allowed if a.dtype == DTYPES[d]), None)
            if dtype is None:
                raise ProtocolError("bad_request", f"observation '{key}' has dtype {a.dtype} (takes "
                                                   f"{' or '.join(allowed)})")
            tail = "B, n_obs_steps, " + (", ".join(map(str, want)) if want else ("H, W, 3" if image else "D"))
            if (a.ndim != rank or a.shape[1] != policy.n_obs_steps or (want and list(a.shape[2:]) != want)
                    or (image and a.shape[-1] != 3)):
                raise ProtocolError("bad_request", f"observation '{key}' has shape {list(a.shape)}, the policy "
                                                   f"takes ({tail}) with n_obs_steps {policy.n_obs_steps}")
            if batch is None:
                batch = a.shape[0]
            elif a.shape[0] != batch:
                raise ProtocolError("bad_request", f"observation '{key}' has {a.shape[0]} rows, the others {batch}")
            obs[key] = a
        if not batch:
            raise ProtocolError("bad_request", "a predict request needs at least one row")
        if batch > self.max_batch:
            raise ProtocolError("too_large", f"batch of {batch} rows is above the limit of {self.max_batch}")
        return obs, batch

    def _generators(self, header: dict, arrays: dict[str, np.ndarray], batch: int):
        """One generator per row from the request's ``seeds`` or ``rng_state``; None
        when it sends neither (the noise is then not reproducible)."""
        seeds, state = header.get("seeds"), arrays.get("rng_state")
        if seeds is not None and state is not None:
            raise ProtocolError("bad_request", "send either seeds or rng_state, not both")
        if seeds is not None:
            if (not isinstance(seeds, list) or len(seeds) != batch
                    or any(not isinstance(s, int) or isinstance(s, bool) for s in seeds)):
                raise ProtocolError("bad_request", f"seeds must be a list of {batch} integers (one per row)")
            return [generator_for(s) for s in seeds]
        if state is None:
            return None
        if not self.state_bytes:
            raise ProtocolError("bad_request", "this server has no torch: send seeds, not rng_state")
        import torch                    # state_bytes > 0: torch is installed
        if state.dtype != np.uint8 or state.shape != (batch, self.state_bytes):
            raise ProtocolError("bad_request", f"rng_state must be uint8 [{batch}, {self.state_bytes}], got "
                                               f"{state.dtype} {list(state.shape)}")
        gens = []
        for row in state:
            g = torch.Generator()
            try:
                g.set_state(torch.from_numpy(row.copy()))
            except RuntimeError as exc:
                raise ProtocolError("bad_request", f"rng_state is not a torch generator state: {exc}") from None
            gens.append(g)
        return gens

    def _request(self, header: dict, arrays: dict[str, np.ndarray]):
        """A predict request's checked inputs: (obs, rows, steps, generators)."""
        obs, batch = self._observations(arrays)
        steps = header.get("steps")
        if steps is not None and (not isinstance(steps, int) or isinstance(steps, bool) or not 1 <= steps <= MAX_STEPS):
            raise ProtocolError("bad_request", f"steps must be null or an integer in 1..{MAX_STEPS}, got {steps!r}")
        return obs, batch, steps, self._generators(header, arrays, batch)

    def _predict(self, header: dict, arrays: dict[str, np.ndarray]) -> tuple[dict, dict[str, np.ndarray]]:
        obs, batch, steps, gens = self._request(header, arrays)
        policy = self.policy
        try:
            actions, server_ms = self._call(obs, steps, gens)
            self.calls += 1
        except Exception as exc:  # noqa: BLE001 - the policy refused these inputs: one line to the client
            text = str(exc).strip().splitlines()
            raise ProtocolError("predict_failed", f"{type(exc).__name__}: {text[0] if text else ''}") from None
        actions = np.asarray(actions, dtype=np.float32)
        if actions.shape != (batch, policy.horizon, policy.action_dim):
            raise ProtocolError("internal", f"the policy gave actions of shape {list(actions.shape)}")
        out = {"actions": actions}
        if "rng_state" in arrays:
            out["rng_state"] = np.stack([g.get_state().numpy() for g in gens])
        return {"type": "predict", "info": getattr(policy, "last_info", {}) or {}, "server_ms": server_ms}, out


def _split(frames: list[bytes]) -> tuple[list[bytes], list[bytes]] | None:
    """(routing envelope, request body) of a ROUTER socket's frames -- [peer id, (empty
    delimiter of a REQ peer), header, buffers...] -- or None when there is no body."""
    if len(frames) < 2:
        return None
    cut = 2 if len(frames[1]) == 0 else 1
    return frames[:cut], frames[cut:]


def serve_policy(policy, description: dict, host: str = "127.0.0.1", port: int = DEFAULT_PORT,
                 max_batch: int = MAX_BATCH, max_bytes: int = MAX_BYTES, announce=print,
                 stop: threading.Event | None = None, gather: int = 1, gather_ms: float = 0.0) -> None:
    """Serve ``policy`` until ``stop`` is set or Ctrl-C; ``announce(line)`` gets the address."""
    server = PolicyServer(policy, description, host, port, max_batch, max_bytes, gather, gather_ms)
    try:
        announce(f"serving {description.get('checkpoint') or 'a policy'} on {server.address} (protocol {PROTOCOL})")
        server.serve_forever(stop)
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
