"""Per-call overhead of a policy served by ``dpkit serve`` over in-process ``predict_chunk``.

    python benchmarks/serve_overhead.py [--ckpt DIR] [--calls 1000] [--steps 1] [--threads 1]
                                        [--out benchmarks/results/serve_overhead.json]

The tiny state policy (the ``tiny`` preset with state inputs; random weights unless
``--ckpt``: the time of a call does not depend on them) at batch 1, on loopback: the
server runs in a subprocess (``dpkit serve --threads T``), the client is a
:class:`~dpkit.serve.remote.RemotePolicy` sending the generator state (``rng_state``,
as ``dpkit eval --remote`` does). Remote and local calls alternate, each with a fresh
seeded generator, and the same observation; overhead = median(remote) - median(local)
in ms, and the median of the per-round differences. The reply's own ``server_ms`` (the
server's time for the policy call) gives the overhead on the same calls too: median(remote
round trip - server_ms), free of the noise between two different calls. A ``ping`` round
trip (no policy work) is timed too. The goal: overhead <= 1 ms.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from dpkit.config import from_dict, to_dict
from dpkit.envs.config import PushCubeConfig
from dpkit.factory import load_policy
from dpkit.policy.config import PolicyConfig, preset
from dpkit.policy.diffusion_policy import DiffusionPolicy
from dpkit.policy.normalizer import Normalizer
from dpkit.serve.remote import RemotePolicy

STATS = {"ee_pos": {"min": [0.15, -0.45], "max": [0.75, 0.45]},
         "cube_pose": {"min": [0.28, -0.35, -1.0, -1.0], "max": [0.4, 0.35, 1.0, 1.0]},
         "action": {"min": [0.15, -0.45], "max": [0.75, 0.45]}}


def tiny_state_checkpoint(path: Path) -> Path:
    cfg = from_dict(PolicyConfig, {**preset("tiny")["policy"], "obs": ["state"]})
    torch.manual_seed(0)
    meta = {"env_config": to_dict(PushCubeConfig()), "action_mode": "ee_abs"}
    return DiffusionPolicy.build(cfg, 6, 2, Normalizer(STATS), meta).save(path)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ckpt", default="")
    ap.add_argument("--calls", type=int, default=1000)
    ap.add_argument("--steps", type=int, default=1)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", default="benchmarks/results/serve_overhead.json")
    ap.add_argument("--note", default="", help="a word on the machine's load, kept in the JSON")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    tmp = tempfile.TemporaryDirectory()
    ckpt = Path(args.ckpt) if args.ckpt else tiny_state_checkpoint(Path(tmp.name) / "tiny-state")
    proc = subprocess.Popen([sys.executable, "-m", "dpkit", "serve", str(ckpt), "--port", "0",
                             "--threads", str(args.threads)], stdout=subprocess.PIPE, text=True,
                            env={**os.environ, "OMP_NUM_THREADS": str(args.threads)})
    line = proc.stdout.readline()
    address = line.split("tcp://")[1].split()[0]
    load_before = os.getloadavg()
    try:
        local = load_policy(ckpt)
        remote = RemotePolicy(address)
        rng = np.random.default_rng(0)
        obs = {"ee_pos": rng.uniform(0.2, 0.6, (1, 2, 2)).astype(np.float32),
               "cube_pose": rng.uniform(0.0, 0.4, (1, 2, 3)).astype(np.float32)}
        fns = {"local": lambda g: local.predict_chunk(obs, steps=args.steps, generators=g),
               "remote": lambda g: remote.predict_chunk(obs, steps=args.steps, generators=g)}
        times: dict[str, list[float]] = {"local": [], "remote": [], "ping": []}
        same_calls: list[float] = []   # remote round trip - the server's own time for that call
        for i in range(args.calls + 20):
            for name, fn in fns.items():
                g = [torch.Generator().manual_seed(i)]
                t = time.perf_counter()
                fn(g)
                if i >= 20:
                    times[name].append(time.perf_counter() - t)
                    if name == "remote" and remote.last_server_ms is not None:
                        same_calls.append(times[name][-1] - remote.last_server_ms / 1000)
            t = time.perf_counter()
            remote.client.request({"type": "ping"})
            if i >= 20:
                times["ping"].append(time.perf_counter() - t)
        remote.close()
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(20)
    ms = {k: 1000 * statistics.median(v) for k, v in times.items()}
    paired = 1000 * statistics.median(r - loc for r, loc in zip(times["remote"], times["local"]))
    load_after = os.getloadavg()
    result = {
        "what": "RemotePolicy.predict_chunk vs in-process predict_chunk, tiny state policy, batch 1, loopback",
        "calls": args.calls, "steps": args.steps, "threads": args.threads, "sampler": local.sampler,
        "local_ms": round(ms["local"], 4), "remote_ms": round(ms["remote"], 4),
        "overhead_ms": round(ms["remote"] - ms["local"], 4), "overhead_paired_median_ms": round(paired, 4),
        "overhead_same_calls_ms": round(1000 * statistics.median(same_calls), 4) if same_calls else None,
        "ping_rtt_ms": round(ms["ping"], 4),
        "p90_ms": {k: round(1000 * float(np.percentile(v, 90)), 4) for k, v in times.items()},
        "goal_overhead_ms": 1.0, "meets_goal": (ms["remote"] - ms["local"]) <= 1.0,
        "machine": {"cpus": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version(),
                    "torch": torch.__version__, "loadavg_before": [round(x, 2) for x in load_before],
                    "loadavg_after": [round(x, 2) for x in load_after], "note": args.note},
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
