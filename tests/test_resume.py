"""Exact resume of an image policy (issue 30, item 5): a training killed with SIGKILL at a
random step after its first checkpoint and resumed with ``--resume`` ends with the same
bytes as the uninterrupted run -- the saved policy (EMA weights), the raw weights, the
AdamW moments and the EMA shadow in ``train_state``, and every logged loss -- with random
crops of the camera images and 2 torch threads.

No polling race: the test waits for a checkpoint by reading the step in
``train_state/state.json`` (written whole, under a temporary name, then renamed), not by
counting lines of a log that is written as it goes.
"""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from conftest import SMALL_POLICY

STEPS, EVERY = 60, 6          # long enough that the kill lands before the last checkpoint on a fast machine
# state + one camera, 32x32 images randomly cropped to 28 (SMALL_POLICY), 2 threads
IMAGE = ["--obs", "state,rgb", "--train.batch_size", "8", "--train.steps", str(STEPS),
         "--train.ckpt_every", str(EVERY), "--train.val_every", "1000", "--train.threads", "2", *SMALL_POLICY]


@pytest.fixture(scope="module")
def rgb_store(tmp_path_factory):
    from dpkit.envs import PushCubeConfig
    from dpkit.record.recorder import RecordConfig, record
    store = tmp_path_factory.mktemp("resume") / "rgb.zarr"
    record(RecordConfig(out=str(store), episodes=2, workers=1, obs=("state", "rgb"),
                        env=PushCubeConfig(image_size=32), progress=False))
    return store


def _train(*args, **popen):
    cmd = [sys.executable, "-m", "dpkit", "train", *map(str, args)]
    if popen:
        return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]


def _saved_step(run) -> int:
    """The step of the checkpoint in ``run`` (-1: none yet, or being replaced right now)."""
    try:
        return int(json.loads((run / "train_state" / "state.json").read_text())["step"])
    except (OSError, ValueError, KeyError):
        return -1


def _losses(run) -> dict[int, float]:
    return {d["step"]: d["loss"] for d in map(json.loads, (run / "losses.jsonl").read_text().splitlines())}


@pytest.mark.slow
def test_image_policy_resumed_after_sigkill_is_bit_identical(rgb_store, tmp_path):
    from safetensors.torch import load_file

    args = ["--data", rgb_store, *IMAGE]
    full = tmp_path / "full"
    _train("--out", full, *args)

    # Kill at a random step past the first checkpoint (a fixed seed: the same draw every run).
    wait_s = float(np.random.default_rng(5).uniform(0.0, 0.3))
    run = tmp_path / "killed"
    proc = _train("--out", run, *args, popen=True)
    try:
        deadline = time.monotonic() + 600
        while _saved_step(run) < EVERY and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        time.sleep(wait_s)
        assert proc.poll() is None, "the run ended before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
    killed_at = _saved_step(run) if _saved_step(run) >= 0 else EVERY
    assert EVERY <= killed_at < STEPS and killed_at % EVERY == 0, killed_at
    assert max(_losses(run)) < STEPS                       # it really stopped before the end
    _train("--resume", run)

    a, b = _losses(full), _losses(run)
    assert sorted(b) == list(range(1, STEPS + 1))
    assert [s for s in a if a[s] != b[s]] == [], "losses differ after the resume"
    for rel in ("policy/policy.safetensors", "train_state/state.safetensors"):
        ta, tb = load_file(str(full / rel)), load_file(str(run / rel))
        assert sorted(ta) == sorted(tb), rel
        differ = [k for k in ta if not (ta[k].shape == tb[k].shape and bool((ta[k] == tb[k]).all()))]
        assert differ == [], f"{rel}: {len(differ)} tensors differ, e.g. {differ[:3]}"
        assert (full / rel).read_bytes() == (run / rel).read_bytes(), rel
    state = load_file(str(run / "train_state" / "state.safetensors"))
    assert any(".exp_avg_sq" in k for k in state) and any(k.startswith("ema.") for k in state)
    assert any(k.startswith("model.encoder.") for k in state)          # the image encoder is in it
    ja, jb = (json.loads((r / "train_state" / "state.json").read_text()) for r in (full, run))
    for key in ("step", "optimizer", "ema", "lr_schedule", "last_loss", "last_val", "tensors_crc32"):
        assert ja[key] == jb[key], key


def test_resume_after_a_kill_between_the_checkpoint_renames(tiny_policy, tmp_path, capsys):
    """A checkpoint replaces ``train_state`` by two renames (old away, new in); killed between
    them, the run has only ``.train_state.old-PID``: --resume goes on from it."""
    import shutil

    from conftest import run_cli
    run = tmp_path / "run"
    shutil.copytree(tiny_policy, run)
    step = _saved_step(run)
    (run / "train_state").rename(run / ".train_state.old-4242")
    code, out, err = run_cli(["train", "--resume", str(run), "--train.steps", str(step + 2)], capsys)
    assert code == 0, err
    assert _saved_step(run) == step + 2 and sorted(_losses(run)) == list(range(1, step + 3))
