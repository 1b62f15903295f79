"""The policy server's wire format (docs/policy-server.md): no pickle, only JSON and raw arrays.

A message is a ZeroMQ multipart message ``[header, buffer_0, buffer_1, ...]``. The
header is a UTF-8 JSON object; its ``arrays`` list names every buffer in order
(``key``, ``dtype`` from :data:`DTYPES`, ``shape``), and each buffer holds exactly
that many bytes of a C-ordered little-endian array. Everything here needs only
numpy (and torch, where installed, for :func:`generator_for`): docs/policy-server.md is enough to
speak it from any Python with pyzmq and numpy.
"""

from __future__ import annotations

import json
import math
import re

import numpy as np

from dpkit.config import DpkitError

PROTOCOL = 1                       # bumped on any change a peer of the old version would misread
DEFAULT_PORT = 5555
MAX_BATCH = 256                    # rows of one predict request
MAX_BYTES = 64 * 2 ** 20           # header and buffers of one request together
MAX_STEPS = 1000                   # denoising steps one request may ask for
TIMEOUT_S = 30.0                   # the client's wait for a reply

# The dtypes a buffer may have, by their names in a header (always little-endian).
DTYPES = {"float32": np.dtype("<f4"), "float64": np.dtype("<f8"), "uint8": np.dtype("u1"),
          "int64": np.dtype("<i8"), "int32": np.dtype("<i4"), "bool": np.dtype("?")}

# Error codes of an error reply (``{"type": "error", "code": ..., "error": ...}``).
ERROR_CODES = ("bad_message", "protocol", "unknown_type", "bad_array", "too_large", "bad_request",
               "predict_failed", "internal")

_ADDRESS = re.compile(r"^(?:tcp://)?(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):([0-9]{1,5})$")


def parse_address(text: str) -> tuple[str, int]:
    """(host, port) of ``HOST:PORT`` or ``tcp://HOST:PORT``."""
    m = _ADDRESS.match(str(text).strip())
    if not m or not 0 < int(m.group(2)) < 65536:
        raise DpkitError(f"a policy server address is HOST:PORT, got '{text}'")
    return m.group(1), int(m.group(2))


def endpoint(text: str) -> str:
    """``tcp://HOST:PORT`` of an address."""
    host, port = parse_address(text)
    return f"tcp://{host}:{port}"


class ProtocolError(Exception):
    """A message that breaks the protocol; ``code`` is one of :data:`ERROR_CODES`."""

    def __init__(self, code: str, message: str):
        super().__init__(message)
        self.code = code


def dtype_name(dtype) -> str:
    """The header name of a numpy dtype; one outside :data:`DTYPES` is refused."""
    dt = np.dtype(dtype)
    for name, allowed in DTYPES.items():
        if dt == allowed or (dt.kind == allowed.kind and dt.itemsize == allowed.itemsize):
            return name
    raise ProtocolError("bad_array", f"dtype {dt} cannot be sent (allowed: {', '.join(DTYPES)})")


def encode(header: dict, arrays: dict[str, np.ndarray] | None = None) -> list[bytes]:
    """The frames of a message: ``header`` (given its ``arrays`` list) and the arrays' bytes."""
    header = dict(header)
    specs, buffers = [], []
    for key, a in (arrays or {}).items():
        name = dtype_name(a.dtype)
        a = np.ascontiguousarray(a, dtype=DTYPES[name])
        specs.append({"key": key, "dtype": name, "shape": list(a.shape)})
        buffers.append(a.tobytes())      # tobytes: a plain bytes frame, whatever the source's memory
    header["arrays"] = specs
    return [json.dumps(json_safe(header), allow_nan=False).encode("utf-8")] + buffers


def _shape(value, where: str) -> tuple[int, ...]:
    if not isinstance(value, list) or len(value) > 16:
        raise ProtocolError("bad_array", f"{where}: shape must be a list of at most 16 sizes")
    for n in value:
        if not isinstance(n, int) or isinstance(n, bool) or n < 0:
            raise ProtocolError("bad_array", f"{where}: shape {value} holds a size that is not a "
                                             f"non-negative integer")
    return tuple(value)


def decode(frames: list[bytes]) -> tuple[dict, dict[str, np.ndarray]]:
    """(header, {key: array}) of a message's frames; anything malformed raises
    :class:`ProtocolError`. The arrays are writable copies."""
    if not frames:
        raise ProtocolError("bad_message", "empty message")
    try:
        header = json.loads(bytes(frames[0]).decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise ProtocolError("bad_message", f"header is not UTF-8 JSON: {exc}") from None
    if not isinstance(header, dict):
        raise ProtocolError("bad_message", "header must be a JSON object")
    specs = header.get("arrays", [])
    if not isinstance(specs, list):
        raise ProtocolError("bad_message", "header 'arrays' must be a list")
    if len(specs) != len(frames) - 1:
        raise ProtocolError("bad_message", f"header lists {len(specs)} arrays but the message has "
                                           f"{len(frames) - 1} buffers")
    arrays: dict[str, np.ndarray] = {}
    for i, (spec, buf) in enumerate(zip(specs, frames[1:])):
        if not isinstance(spec, dict) or not isinstance(spec.get("key"), str):
            raise ProtocolError("bad_array", f"array {i}: needs a string 'key'")
        key = spec["key"]
        if key in arrays:
            raise ProtocolError("bad_array", f"array '{key}' is given twice")
        dtype = spec.get("dtype")
        if dtype not in DTYPES:
            raise ProtocolError("bad_array", f"array '{key}': dtype {dtype!r} is not allowed "
                                             f"(allowed: {', '.join(DTYPES)})")
        shape = _shape(spec.get("shape"), f"array '{key}'")
        want = math.prod(shape) * DTYPES[dtype].itemsize
        if len(buf) != want:
            raise ProtocolError("bad_array", f"array '{key}': {len(buf)} bytes, but {dtype} {list(shape)} "
                                             f"takes {want}")
        arrays[key] = np.frombuffer(buf, dtype=DTYPES[dtype]).reshape(shape).copy()
    return header, arrays


def error_reply(code: str, message: str, request_id=None) -> list[bytes]:
    """The frames of an error reply (one line of text; the request's ``id`` if it had one)."""
    line = (str(message).strip().splitlines() or [code])[0]
    header = {"type": "error", "ok": False, "protocol": PROTOCOL, "code": code, "error": line}
    if request_id is not None:
        header["id"] = request_id
    return encode(header)


def _torch():
    try:
        import torch
    except ImportError:            # a server of another framework (dpkit.serve.adapter) may have none
        return None
    return torch


def generator_for(seed: int):
    """The torch generator the server draws a row's noise from when a request sends
    integer ``seeds`` (also for a local policy that is to give the same actions); in a
    Python without torch, a ``numpy.random.Generator`` of the same seed."""
    torch = _torch()
    if torch is None:
        return np.random.default_rng(int(seed) % (2 ** 63))
    return torch.Generator().manual_seed(int(seed) % (2 ** 63))


def rng_state_bytes() -> int:
    """Bytes of a torch CPU generator's state (``rng_state`` rows; 5056 for mt19937);
    0 without torch (then only ``seeds`` can be served)."""
    torch = _torch()
    return int(torch.Generator().get_state().numel()) if torch is not None else 0


def json_safe(value):
    """``value`` with numpy scalars and arrays as plain numbers and lists (an ``info``
    value of a reply); non-finite floats become null."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return str(value)
