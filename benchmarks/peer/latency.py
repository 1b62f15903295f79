"""Latency per chunk at batch 1: dpkit's policy in-process, LeRobot's in-process, LeRobot's through the adapter.

    python benchmarks/peer/latency.py DPKIT_CKPT LEROBOT_RUN DATASET_DIR [--calls 300] [--out R.json]

All on 1 thread, one after another (nothing else should run). dpkit: ``load_policy(CKPT)
.predict_chunk`` at K = 10 and 1. LeRobot in-process: ``lerobot_server.py --time`` in
LeRobot's venv (the adapter's policy object, no socket). LeRobot remote: the same policy
served by ``lerobot_server.py`` and called with dpkit's ``RemotePolicy`` (generator states
travel, as in ``dpkit eval --remote``). The adapter's overhead = median(remote) - median(in-process)
(two processes, two moments), and on the same calls: the median of (round trip - the server's own
time for the policy call, the reply's ``server_ms``), which does not depend on how fast the
network ran in either process.
"""

import argparse
import json
import os
import subprocess
import time
from pathlib import Path

import numpy as np
import torch

from dpkit.factory import load_policy
from dpkit.serve.remote import RemotePolicy
from peer_meta import image_shapes, obs_shapes, read_peer  # this folder

ap = argparse.ArgumentParser()
ap.add_argument("dpkit_ckpt")
ap.add_argument("lerobot_run", type=Path)
ap.add_argument("dataset")
ap.add_argument("--calls", type=int, default=300)
ap.add_argument("--port", type=int, default=5563)
ap.add_argument("--out", type=Path)
args = ap.parse_args()
torch.set_num_threads(1)
here = Path(__file__).resolve().parent
lr_python = os.environ.get("LEROBOT_PYTHON", "/work/lerobot-venv/bin/python")
ckpt = args.lerobot_run / "checkpoints" / "last" / "pretrained_model"
env = {**os.environ, "PYTHONPATH": str(here.parents[1] / "src")}
peer = read_peer(args.dataset)
cameras = image_shapes(peer)
obs = {k: (np.full((1, 2, *shape), 90, np.uint8) if k in cameras
           else np.full((1, 2, *shape), 0.4 if k == "ee_pos" else 0.3, np.float32))
       for k, shape in obs_shapes(peer).items()}


def timed(fn, k, served=None):
    """Median ms per call after 10 warm-up calls, and (with ``served``, a RemotePolicy) the
    median of (round trip - the reply's server_ms) over the same calls, else None."""
    times, overheads = [], []
    for i in range(args.calls + 10):
        t = time.perf_counter()
        fn(obs, steps=k, generators=[torch.Generator().manual_seed(i)])
        times.append(1000 * (time.perf_counter() - t))
        if served is not None:
            overheads.append(times[-1] - served.last_server_ms)
    return float(np.median(times[10:])), (float(np.median(overheads[10:])) if overheads else None)


out = {"calls": args.calls, "threads": 1, "batch": 1}
policy = load_policy(args.dpkit_ckpt)
out["dpkit_in_process_ms"] = {str(k): timed(policy.predict_chunk, k)[0] for k in (10, 1)}
direct = subprocess.run([lr_python, str(here / "lerobot_server.py"), str(ckpt), "--dataset", args.dataset,
                         "--threads", "1", "--time", str(args.calls)], capture_output=True, text=True, env=env,
                        check=True)
out["lerobot_in_process_ms"] = json.loads(direct.stdout.strip().splitlines()[-1])["median_ms"]
server = subprocess.Popen([lr_python, str(here / "lerobot_server.py"), str(ckpt), "--dataset", args.dataset,
                           "--threads", "1", "--port", str(args.port)], stdout=subprocess.PIPE,
                          stderr=subprocess.DEVNULL, text=True, env=env)
try:
    for line in server.stdout:
        if line.startswith("serving"):
            break
    with RemotePolicy(f"127.0.0.1:{args.port}") as remote:
        both = {str(k): timed(remote.predict_chunk, k, served=remote) for k in (10, 1)}
        out["lerobot_remote_ms"] = {k: v[0] for k, v in both.items()}
        out["adapter_overhead_same_calls_ms"] = {k: v[1] for k, v in both.items()}
finally:
    server.terminate()
    server.wait(10)
out["adapter_overhead_ms"] = {k: out["lerobot_remote_ms"][k] - out["lerobot_in_process_ms"][k] for k in ("10", "1")}
print(json.dumps(out, indent=1))
if args.out:
    args.out.write_text(json.dumps(out, indent=1))
