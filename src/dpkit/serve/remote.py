"""A policy served by ``dpkit serve``, behind the common policy interface.

:class:`RemotePolicy` asks the server for its description (``hello``) and then runs
the closed loop of :class:`dpkit.policy.base.Policy` here, sending each batched
``predict_chunk`` over the socket. Its noise is the same as in-process: a call's
torch generators (one per env slot, seeded by the episode's seed) travel as their
states (``rng_state``) and come back advanced, so a rollout with a RemotePolicy
gives the very actions the checkpoint gives in-process (same torch build, same
threads). Where the server's torch generator state has another size, each row
sends an integer seed drawn from its generator instead: as reproducible, but other
noise than in-process.
"""

from __future__ import annotations

import numpy as np

from dpkit import __version__
from dpkit.config import DpkitError
from dpkit.policy.base import Policy
from dpkit.serve.protocol import PROTOCOL, TIMEOUT_S, ProtocolError, decode, encode, endpoint, rng_state_bytes

class Client:
    """Requests to one policy server: a REQ socket that waits ``timeout_s`` for each reply
    (after a timeout the socket is replaced, so a late reply cannot be mistaken for the
    next one)."""

    def __init__(self, address: str, timeout_s: float = TIMEOUT_S):
        import zmq
        self.address = endpoint(address)
        self.timeout_s = float(timeout_s)
        self._ctx = zmq.Context()
        self._sock = None

    def _socket(self):
        import zmq
        if self._sock is None:
            s = self._ctx.socket(zmq.REQ)
            s.setsockopt(zmq.LINGER, 0)
            s.setsockopt(zmq.RCVTIMEO, max(1, int(self.timeout_s * 1000)))
            s.setsockopt(zmq.SNDTIMEO, max(1, int(self.timeout_s * 1000)))
            s.connect(self.address)
            self._sock = s
        return self._sock

    def _drop(self) -> None:
        if self._sock is not None:
            self._sock.close(linger=0)
            self._sock = None

    def request(self, header: dict, arrays: dict[str, np.ndarray] | None = None) -> tuple[dict, dict]:
        """(reply header, reply arrays) of one request; an error reply, a timeout or a
        malformed reply raises :class:`DpkitError`."""
        import zmq
        try:
            frames = encode({"protocol": PROTOCOL, **header}, arrays)
        except ProtocolError as exc:
            raise DpkitError(f"cannot send to the policy server: {exc}") from None
        sock = self._socket()
        try:
            sock.send_multipart(frames)
            reply = sock.recv_multipart()
        except zmq.Again:
            self._drop()
            raise DpkitError(f"no reply from the policy server at {self.address} within {self.timeout_s:g} s "
                             f"(is dpkit serve running there?)") from None
        try:
            head, out = decode(reply)
        except ProtocolError as exc:
            raise DpkitError(f"malformed reply from the policy server at {self.address}: {exc}") from None
        if head.get("type") == "error" or head.get("ok") is False:
            raise DpkitError(f"policy server at {self.address}: {head.get('error', 'error reply')}")
        if head.get("protocol") != PROTOCOL:
            raise DpkitError(f"policy server at {self.address} speaks protocol {head.get('protocol')!r}, "
                             f"this dpkit {PROTOCOL}")
        return head, out

    def hello(self) -> dict:
        """The server's hello reply (protocol, dpkit version, ``policy`` description, limits)."""
        head, _ = self.request({"type": "hello", "client": f"dpkit {__version__}"})
        if not isinstance(head.get("policy"), dict):
            raise DpkitError(f"policy server at {self.address} sent a hello without a policy description")
        return head

    def close(self) -> None:
        self._drop()
        self._ctx.term()


class RemotePolicy(Policy):
    """The policy served at ``address`` (``HOST:PORT``). ``noise``: ``state`` sends each
    row's generator state (remote == in-process), ``seed`` an integer seed drawn from it
    (reproducible, other noise); ``state`` falls back to ``seed`` where the server's
    generator state has another size."""

    def __init__(self, address: str, timeout_s: float = TIMEOUT_S, noise: str = "state"):
        if noise not in ("state", "seed"):
            raise DpkitError(f"unknown noise mode '{noise}' (known: state, seed)")
        self.client = Client(address, timeout_s)
        self.address = self.client.address
        try:
            self.hello = self.client.hello()
            d = self.hello["policy"]
            self.description = d
            self.n_obs_steps = int(d["n_obs_steps"])
            self.horizon = int(d["horizon"])
            self.n_action_steps = int(d["n_action_steps"])
            self.action_dim = int(d["action_dim"])
            self.default_steps = int(d["default_steps"])
            self.obs_keys = tuple(d["obs_keys"])
            self.image_keys = tuple(d["image_keys"])
        except (KeyError, TypeError, ValueError) as exc:
            self.client.close()
            raise DpkitError(f"policy server at {self.address} sent an incomplete description ({exc})") from None
        except DpkitError:
            self.client.close()
            raise
        self.meta = dict(d.get("meta") or {})
        self.sampler = d.get("sampler")
        self.noise = noise if self.hello.get("rng_state_bytes") == rng_state_bytes() else "seed"
        self.last_info: dict = {}
        self.last_server_ms: float | None = None
        self.reset()

    def predict_chunk(self, obs_batch: dict[str, np.ndarray], steps: int | None = None,
                      generators=None) -> np.ndarray:
        import torch
        arrays = {}
        for key in self.obs_keys:
            if obs_batch.get(key) is None:
                raise DpkitError(f"observation lacks '{key}' (policy inputs: {', '.join(self.obs_keys)})")
            arrays[f"obs.{key}"] = np.asarray(obs_batch[key])
        header = {"type": "predict", "steps": None if steps is None else int(steps)}
        if generators is not None and self.noise == "state":
            arrays["rng_state"] = np.stack([g.get_state().numpy() for g in generators])
        elif generators is not None:
            header["seeds"] = [int(torch.randint(0, 2 ** 63 - 1, (1,), generator=g)) for g in generators]
        head, out = self.client.request(header, arrays)
        actions = out.get("actions")
        batch = len(arrays[f"obs.{self.obs_keys[0]}"]) if self.obs_keys else None
        if actions is None or actions.shape != (batch, self.horizon, self.action_dim):
            raise DpkitError(f"policy server at {self.address} sent actions of shape "
                             f"{None if actions is None else list(actions.shape)}")
        if "rng_state" in arrays:
            states = out.get("rng_state")
            if states is None or states.shape != arrays["rng_state"].shape:
                raise DpkitError(f"policy server at {self.address} did not send the generators' states back")
            for g, s in zip(generators, states):
                g.set_state(torch.from_numpy(s))
        self.last_info = head.get("info") or {}
        ms = head.get("server_ms")      # the server's own time for the policy call (optional field)
        self.last_server_ms = float(ms) if isinstance(ms, (int, float)) and not isinstance(ms, bool) else None
        return actions

    def close(self) -> None:
        self.client.close()

    def __enter__(self) -> "RemotePolicy":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
