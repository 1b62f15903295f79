"""Diffusion policy: model, interface, checkpoints, training and exact resume."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from conftest import SMALL_POLICY, run_cli
from dpkit.config import DpkitError, from_dict
from dpkit.envs import PushCubeConfig
from dpkit.policy.config import PolicyConfig, preset
from dpkit.policy.diffusion import DiffusionModel
from dpkit.factory import load_policy
from dpkit.policy.diffusion_policy import DiffusionPolicy
from dpkit.policy.encoder import ResNetGN, crop_images
from dpkit.policy.normalizer import Normalizer
from dpkit.record.recorder import RecordConfig, record

SMALL = SMALL_POLICY


@pytest.fixture(scope="module")
def stores(tmp_path_factory):
    root = tmp_path_factory.mktemp("stores")
    state = root / "state.zarr"
    record(RecordConfig(out=str(state), episodes=2, workers=1, progress=False))
    rgb = root / "rgb.zarr"
    record(RecordConfig(out=str(rgb), episodes=2, workers=1, obs=("state", "rgb"),
                        env=PushCubeConfig(image_size=32), progress=False))
    return state, rgb


@pytest.fixture(scope="module")
def trained(tiny_policy):
    return tiny_policy


def test_presets_build_and_count_parameters():
    for name, expect in (("tiny", (3e5, 6e6)), ("chi2023", (5e7, 9e7))):
        cfg = from_dict(PolicyConfig, {**preset(name)["policy"], "obs": ["rgb"]})
        m = DiffusionModel(cfg, lowdim_dim=2, action_dim=2)
        n = sum(p.numel() for p in m.parameters())
        assert expect[0] < n < expect[1], (name, n)


def test_resnet_and_crop_shapes():
    cfg = from_dict(PolicyConfig, preset("tiny")["policy"]).encoder
    net = ResNetGN(cfg)
    assert net(torch.zeros(3, 3, 84, 84)).shape == (3, cfg.feature_dim)
    x = torch.arange(2 * 3 * 96 * 96, dtype=torch.float32).reshape(2, 3, 96, 96)
    g = torch.Generator().manual_seed(0)
    a, b = crop_images(x, 84, True, g), crop_images(x, 84, False)
    assert a.shape == b.shape == (2, 3, 84, 84)
    assert torch.equal(b, x[:, :, 6:90, 6:90])


def test_prediction_types_and_final_tanh():
    for pt in ("epsilon", "sample", "v_prediction"):
        cfg = from_dict(PolicyConfig, {"unet": {"down_dims": [16, 32], "step_embed_dim": 16,
                                                "final_tanh": pt == "sample"},
                                       "diffusion": {"prediction_type": pt}})
        m = DiffusionModel(cfg, 5, 2)
        loss = m.loss({}, torch.zeros(4, 2, 5), torch.rand(4, 16, 2) * 2 - 1)
        assert torch.isfinite(loss)
        x = m.sample(m.encode({}, torch.zeros(2, 2, 5)), 3, "ddim")
        assert x.shape == (2, 16, 2) and x.abs().max() <= 1.0 + 1e-6


def test_normalizer_round_trip():
    n = Normalizer.fit({"a": np.array([[0.0, 5.0], [2.0, 5.0]])})
    x = torch.tensor([[1.0, 5.0]])
    assert torch.allclose(n.normalize("a", torch.tensor([[2.0, 5.0]])), torch.tensor([[1.0, 0.0]]))
    assert torch.allclose(n.unnormalize("a", n.normalize("a", x)), x)


def test_policy_interface_queue_and_batching(trained):
    pol = load_policy(trained)
    assert isinstance(pol, DiffusionPolicy)
    obs = {"ee_pos": np.zeros((3, 2, 2), np.float32), "cube_pose": np.zeros((3, 2, 3), np.float32)}
    chunk = pol.predict_chunk(obs, steps=2)
    assert chunk.shape == (3, 16, 2)
    pol.reset(n_envs=3, seeds=[1, 2, 3])
    single = {"ee_pos": np.zeros((3, 2), np.float32), "cube_pose": np.zeros((3, 3), np.float32)}
    calls = 0
    for step in range(17):
        a = pol.act(single, steps=2)
        assert a.shape == (3, 2)
        calls += len(pol.last_calls)
        if pol.last_calls:
            assert pol.last_calls[0]["batch"] == 3        # the three envs share one call
    assert calls == 3                                      # steps 0, 8, 16: 8 of 16 actions executed
    assert pol.frames_needed(0) is False
    # Same seed, same noise: a slot's actions do not depend on the other slots' seeds.
    pol.reset(n_envs=1, seeds=[2])
    a1 = pol.act({k: v[1:2] for k, v in single.items()}, steps=2)
    pol.reset(n_envs=3, seeds=[7, 2, 9])
    a3 = pol.act(single, steps=2)
    assert np.allclose(a1[0], a3[1], atol=1e-5)


def test_checkpoint_contents(trained):
    meta = json.loads((trained / "policy" / "policy.json").read_text())
    for key in ("policy_config", "normalizer", "env_config", "dataset", "git_commit", "step", "train_loss"):
        assert key in meta, key
    assert meta["dataset"]["fingerprint"] and meta["step"] == 12
    assert (trained / "tensorboard").is_dir() and (trained / "train_config.yaml").is_file()
    assert not list(trained.glob(".*tmp*"))


def test_bad_checkpoints_are_one_line_errors(trained, tmp_path, capsys):
    import shutil
    bad = tmp_path / "bad"
    shutil.copytree(trained / "policy", bad)
    meta = json.loads((bad / "policy.json").read_text())
    meta["schema_version"] = 42
    (bad / "policy.json").write_text(json.dumps(meta))
    with pytest.raises(DpkitError, match="schema version 42"):
        load_policy(bad)
    trunc = tmp_path / "trunc"
    shutil.copytree(trained / "policy", trunc)
    data = (trunc / "policy.safetensors").read_bytes()
    (trunc / "policy.safetensors").write_bytes(data[: len(data) // 2])
    with pytest.raises(DpkitError, match="truncated or corrupted"):
        load_policy(trunc)
    code, _, err = run_cli(["eval", str(trunc), "--out", str(tmp_path / "e"), "--episodes", "1"], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1


@pytest.mark.slow
def test_train_input_errors(stores, tmp_path, capsys):
    code, _, err = run_cli(["train", "--data", str(stores[0]), "--out", str(tmp_path / "x"),
                            "--policy.unet.bogus", "1"], capsys)
    assert code == 2 and "unknown config key 'policy.unet.bogus'" in err
    code, _, err = run_cli(["train", "--data", str(stores[0]), "--out", str(tmp_path / "x"), "--obs", "rgb"],
                           capsys)
    assert code == 2 and "lacks data/rgb" in err and len(err.strip().splitlines()) == 1


@pytest.mark.slow
def test_image_policy_trains_and_acts(stores, tmp_path, capsys):
    out = tmp_path / "rgb"
    code, outtext, err = run_cli(["train", "--data", str(stores[1]), "--out", str(out), "--obs", "rgb",
                                  "--train.steps", "3", *SMALL], capsys)
    assert code == 0, err
    pol = load_policy(out)
    assert pol.image_keys == ("rgb",)
    obs = {"ee_pos": np.zeros((1, 2, 2), np.float32), "rgb": np.zeros((1, 2, 32, 32, 3), np.uint8)}
    assert pol.predict_chunk(obs, steps=1).shape == (1, 16, 2)


def _losses(path: Path) -> dict[int, float]:
    return {d["step"]: d["loss"] for d in map(json.loads, path.read_text().splitlines())}


@pytest.mark.slow
def test_resume_after_kill_repeats_the_uninterrupted_losses(stores, tmp_path):
    args = ["--data", str(stores[0]), "--train.steps", "100", "--train.ckpt_every", "10",
            "--train.val_every", "1000", "--train.threads", "1", *SMALL]
    full = tmp_path / "full"
    subprocess.run([sys.executable, "-m", "dpkit", "train", "--out", str(full), *args], check=True,
                   capture_output=True)
    run = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "dpkit", "train", "--out", str(run), *args],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline:
        time.sleep(0.05)
        f = run / "losses.jsonl"
        if f.exists() and len(f.read_text().splitlines()) >= 25:
            break
    assert proc.poll() is None, "the run ended before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    killed_at = json.loads((run / "train_state" / "state.json").read_text())["step"]
    assert 10 <= killed_at < 100 and killed_at % 10 == 0, killed_at     # however fast the machine
    subprocess.run([sys.executable, "-m", "dpkit", "train", "--resume", str(run)], check=True,
                   capture_output=True)
    a, b = _losses(full / "losses.jsonl"), _losses(run / "losses.jsonl")
    assert sorted(b) == list(range(1, 101))
    assert all(a[s] == b[s] for s in range(1, 101)), [(s, a[s], b[s]) for s in range(1, 101) if a[s] != b[s]][:3]


@pytest.mark.slow
@pytest.mark.parametrize("threads", [1, 2])
def test_same_command_and_seed_give_the_same_weights(stores, tmp_path, threads):
    """Within one install, training is a function of its command and seed: the saved
    policy (EMA weights) and the raw weights with the optimiser moments are equal byte
    for byte, at 1 and at 2 torch threads (docs/policy.md says where this stops)."""
    runs = []
    for name in ("a", "b"):
        out = tmp_path / f"{name}-{threads}"
        subprocess.run([sys.executable, "-m", "dpkit", "train", "--data", str(stores[0]), "--out", str(out),
                        "--train.steps", "15", "--train.ckpt_every", "15", "--train.val_every", "1000",
                        "--train.threads", str(threads), *SMALL], check=True, capture_output=True)
        runs.append(out)
    for rel in ("policy/policy.safetensors", "train_state/state.safetensors"):
        assert (runs[0] / rel).read_bytes() == (runs[1] / rel).read_bytes(), rel


@pytest.mark.slow
def test_compiled_training_keeps_the_weights_names_and_the_losses(stores, tmp_path):
    """--train.compile true compiles in place: the checkpoint has the eager run's keys (so it
    loads and resumes as any other), and the losses follow the eager ones up to rounding."""
    runs = {}
    for name, flag in (("eager", "false"), ("compiled", "true")):
        out = tmp_path / name
        subprocess.run([sys.executable, "-m", "dpkit", "train", "--data", str(stores[0]), "--out", str(out),
                        "--train.steps", "6", "--train.ckpt_every", "6", "--train.val_every", "1000",
                        "--train.threads", "2", "--train.compile", flag, *SMALL], check=True, capture_output=True)
        runs[name] = out
    from safetensors import safe_open
    keys = {}
    for name, out in runs.items():
        with safe_open(str(out / "policy" / "policy.safetensors"), "pt") as f:
            keys[name] = sorted(f.keys())
    assert keys["compiled"] == keys["eager"] and not any("_orig_mod" in k for k in keys["eager"])
    losses = {n: [json.loads(ln)["loss"] for ln in (o / "losses.jsonl").read_text().splitlines()]
              for n, o in runs.items()}
    assert len(losses["compiled"]) == len(losses["eager"]) == 6
    assert np.allclose(losses["compiled"], losses["eager"], rtol=1e-3, atol=1e-5), losses
    policy = load_policy(runs["compiled"] / "policy")        # an ordinary eager policy
    assert policy.n_action_steps > 0
