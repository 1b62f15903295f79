"""dpkit serve CKPT [--host 127.0.0.1] [--port 5555] [--sampler NAME] [--threads N]

Serves the policy until Ctrl-C (or SIGTERM); evaluate it with ``dpkit eval --remote HOST:PORT`` or
call it from any Python with pyzmq and numpy (docs/policy-server.md)."""

from __future__ import annotations

import signal
import sys
import threading
from dataclasses import dataclass

from dpkit.config import DpkitError
from dpkit.serve.protocol import DEFAULT_PORT, MAX_BATCH, MAX_BYTES

USAGE = "CKPT [--host 127.0.0.1] [--port 5555] [--sampler NAME] [--threads N] [--device auto] [--max_batch 256] [--max_mb 64] " \
        "[--gather N --gather_ms MS] [--precision fp32|bf16|fp16] [--engine eager|compile]"
POSITIONAL = "checkpoint"


@dataclass
class Config:
    """Serve a policy checkpoint over ZeroMQ (docs/policy-server.md)."""

    checkpoint: str = ""
    host: str = "127.0.0.1"         # 0.0.0.0: every interface (the server has no authentication)
    port: int = DEFAULT_PORT        # 0: a free port (the printed line names it)
    sampler: str = ""               # replaces the checkpoint's sampler; empty: its own
    threads: int = 1                # torch threads (0: torch's default)
    device: str = "auto"            # the network's device: auto (a CUDA GPU, else MPS, else CPU) | cpu | cuda[:N] | mps
    max_batch: int = MAX_BATCH      # rows of one request
    max_mb: float = MAX_BYTES / 2 ** 20     # MiB of one request
    # > 1: up to this many waiting predict requests (of the same steps and shapes) in one
    # policy call, waiting up to gather_ms after the first for the others: several clients
    # share the network in batched calls (a GPU's use); each row keeps its own noise
    gather: int = 1
    gather_ms: float = 0.0
    precision: str = "fp32"         # the network's passes: fp32 | bf16 | fp16 (torch.autocast)
    engine: str = "eager"           # eager | compile (torch.compile)

    def validate(self) -> None:
        if not self.checkpoint:
            raise DpkitError("serve needs a checkpoint")
        if not 0 <= self.port < 65536:
            raise DpkitError(f"port must be in 0..65535, got {self.port}")
        if self.threads < 0 or self.max_batch < 1 or self.max_mb <= 0:
            raise DpkitError("threads must be non-negative, max_batch and max_mb positive")
        if self.gather < 1 or not 0 <= self.gather_ms <= 1000:
            raise DpkitError(f"gather must be at least 1 and gather_ms in 0..1000, got {self.gather}, {self.gather_ms}")
        if self.sampler:
            from dpkit.policy.samplers import sampler_names
            if self.sampler not in sampler_names():
                raise DpkitError(f"unknown sampler '{self.sampler}' (known: {', '.join(sampler_names())})")
        from dpkit.policy.base import check_engine, check_precision, resolve_device
        resolve_device(self.device)
        self.precision = check_precision(self.precision)
        self.engine = check_engine(self.engine)


def _terminate(signum, frame):
    raise KeyboardInterrupt         # SIGTERM stops the server as Ctrl-C does


def run(cfg: Config) -> int:
    from dpkit.serve.server import serve
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _terminate) if main else None
    try:
        serve(cfg.checkpoint, cfg.host, cfg.port, sampler=cfg.sampler, threads=cfg.threads,
              max_batch=cfg.max_batch, max_bytes=int(cfg.max_mb * 2 ** 20),
              announce=lambda line: print(line, flush=True), device=cfg.device, gather=cfg.gather,
              gather_ms=cfg.gather_ms, precision=cfg.precision, engine=cfg.engine)
    except KeyboardInterrupt:
        print("dpkit serve: stopped", file=sys.stderr)
    finally:
        if main:
            signal.signal(signal.SIGTERM, previous)
    return 0
