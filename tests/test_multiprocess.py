"""Training with several processes (issue 30, item 7): two CPU processes in one gloo group
(``torchrun --nproc_per_node 2 -m dpkit train ...``, docs/policy.md) share every batch,
train one policy, and only the main process writes.

``accelerate launch --cpu --num_processes 2`` starts ONE process on a machine without an
MPI hostfile (Accelerate's simple launcher), so the test uses torchrun, which Accelerate
joins as a multi-CPU group (``dpkit.policy.train._accelerate_options``).

Losses of two processes are not those of one process with the same global batch bit for
bit: each process draws the diffusion noise of its half of the batch from its own
generator (seed, step, rank). The mean loss of the last 10 of 40 steps agrees within 10 % (measured: 0.862 and 0.875).
"""

import json
import subprocess
import sys

import numpy as np
import pytest

from conftest import SMALL_POLICY

STEPS = 40
ARGS = ["--train.steps", str(STEPS), "--train.batch_size", "16", "--train.ckpt_every", "10",
        "--train.val_every", "1000", "--train.threads", "1", "--train.lr", "1e-3", *SMALL_POLICY]
TORCHRUN = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2"]


def _gloo_works() -> str:
    """'' when torchrun can start two CPU processes in a gloo group here, else why not."""
    probe = ("import torch.distributed as d; d.init_process_group('gloo'); "
             "import torch; t = torch.ones(1); d.all_reduce(t); assert t.item() == 2; d.destroy_process_group()")
    r = subprocess.run([*TORCHRUN, "--no-python", sys.executable, "-c", probe], capture_output=True, text=True,
                       timeout=300)
    return "" if r.returncode == 0 else (r.stderr.strip().splitlines() or ["(no output)"])[-1]


def _losses(run):
    return [json.loads(line) for line in (run / "losses.jsonl").read_text().splitlines()]


@pytest.mark.slow
def test_two_cpu_processes_train_one_policy_and_only_the_main_one_writes(tiny_store, tmp_path):
    from dpkit.factory import load_policy

    two = tmp_path / "two"
    r = subprocess.run([*TORCHRUN, "-m", "dpkit", "train", "--data", str(tiny_store), "--out", str(two), *ARGS],
                       capture_output=True, text=True, timeout=900)
    if r.returncode != 0:
        why = _gloo_works()
        if why:
            pytest.skip(f"torchrun cannot start 2 CPU processes in a gloo group here: {why}")
    assert r.returncode == 0, r.stderr[-3000:]
    assert "2 processes share each batch" in r.stdout, r.stdout          # really one group of two
    assert r.stdout.count(f"trained {STEPS} steps") == 1, r.stdout               # one report, the main process's
    # Only the main process wrote: one policy, one state, one log line a step, no leftovers.
    assert sorted(p.name for p in two.iterdir()) == [".dpkit-output.json", "losses.jsonl", "policy",
                                                      "tensorboard", "train_config.yaml", "train_state"]
    assert len(list((two / "tensorboard").iterdir())) == 1
    logged = _losses(two)
    assert [d["step"] for d in logged] == list(range(1, STEPS + 1))
    assert json.loads((two / "train_state" / "state.json").read_text())["step"] == STEPS
    load_policy(two)                                     # the weights load and are finite
    loss2 = np.array([d["loss"] for d in logged])
    assert np.isfinite(loss2).all()
    assert loss2[-10:].mean() < 0.85 * loss2[:5].mean(), loss2           # it learns

    # One process, the same global batch of 16: the same curve within the noise of the draws.
    one = tmp_path / "one"
    r = subprocess.run([sys.executable, "-m", "dpkit", "train", "--data", str(tiny_store), "--out", str(one), *ARGS],
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    loss1 = np.array([d["loss"] for d in _losses(one)])
    assert abs(loss2[-10:].mean() - loss1[-10:].mean()) < 0.1 * loss1[-10:].mean(), (loss1, loss2)
