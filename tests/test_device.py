"""--device: resolving names, the CPU path unchanged, and (where a GPU is) the same chunks on it."""

import numpy as np
import pytest
import torch

from dpkit.config import DpkitError
from dpkit.policy.base import Policy, resolve_device
from dpkit.policy.diffusion_policy import load_diffusion_policy

from conftest import run_cli

cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA GPU on this machine")


def _obs(policy, n=3, seed=0):
    from dpkit.engines.onnx import example_obs       # observations of the right shapes, in range
    return example_obs(policy, n, seed)


def _gens(n):
    return [torch.Generator().manual_seed(10 + i) for i in range(n)]


def test_device_names_resolve_or_fail_in_one_line():
    assert resolve_device("cpu") == torch.device("cpu")
    auto = resolve_device("auto")
    assert auto.type == ("cuda" if torch.cuda.is_available() else auto.type)
    for bad in ("tpu", "cuda:x", "gpu0"):
        with pytest.raises(DpkitError, match="unknown device"):
            resolve_device(bad)
    if not torch.cuda.is_available():
        with pytest.raises(DpkitError, match="no CUDA GPU"):
            resolve_device("cuda:0")


def test_a_policy_kind_without_a_device_path_refuses_a_gpu():
    class Fixed(Policy):
        pass
    assert Fixed().to("cpu").__class__ is Fixed
    with pytest.raises(DpkitError, match="runs on the CPU only"):
        Fixed().to("cuda")


def test_to_cpu_changes_nothing(tiny_policy):
    p = load_diffusion_policy(tiny_policy)
    a = p.predict_chunk(_obs(p), steps=2, generators=_gens(3))
    b = p.to("cpu").predict_chunk(_obs(p), steps=2, generators=_gens(3))
    assert p.device == torch.device("cpu") and np.array_equal(a, b)


def test_eval_and_serve_refuse_a_device_this_machine_lacks(tmp_path, tiny_policy, capsys):
    if torch.cuda.is_available():
        pytest.skip("this machine has a GPU")
    code, _, err = run_cli(["eval", str(tiny_policy), "--out", str(tmp_path / "e"), "--episodes", "1",
                            "--device", "cuda"], capsys)
    assert code == 2 and "no CUDA GPU" in err and len(err.strip().splitlines()) == 1
    code, _, err = run_cli(["serve", str(tiny_policy), "--port", "0", "--device", "tpu"], capsys)
    assert code == 2 and "unknown device" in err


@cuda
@pytest.mark.parametrize("sampler", ["ddim", "ddim_grid", "consistency", "ddpm", "dpmsolver"])
def test_the_gpu_gives_the_cpu_s_chunks_on_the_same_seeded_noise(tiny_policy, sampler):
    cpu = load_diffusion_policy(tiny_policy, sampler=sampler)
    gpu = load_diffusion_policy(tiny_policy, sampler=sampler).to("cuda")
    a = cpu.predict_chunk(_obs(cpu), steps=4, generators=_gens(3))
    b = gpu.predict_chunk(_obs(gpu), steps=4, generators=_gens(3))
    assert isinstance(b, np.ndarray) and np.abs(a - b).max() < 1e-3


@cuda
def test_rtc_guidance_runs_on_the_gpu(tiny_policy):
    cpu, gpu = load_diffusion_policy(tiny_policy), load_diffusion_policy(tiny_policy).to("cuda")
    targets = np.full((3, cpu.horizon, cpu.action_dim), np.nan, np.float32)
    targets[:, 1:4] = 0.01
    weights = np.zeros((3, cpu.horizon), np.float32)
    weights[:, 1:4] = 1.0
    guide = {"targets": targets, "weights": weights}
    a = cpu.predict_chunk(_obs(cpu), steps=4, generators=_gens(3), guide=guide)
    b = gpu.predict_chunk(_obs(gpu), steps=4, generators=_gens(3), guide=guide)
    assert np.abs(a - b).max() < 1e-3


@cuda
def test_eval_on_the_gpu_gives_the_cpu_s_episodes(tmp_path, tiny_policy, capsys):
    import json
    common = ["--episodes", "4", "--seed", "3", "--workers", "0", "--progress", "false", "--plots", "false",
              "--names", "p", "--steps", "2"]
    for dev in ("cpu", "cuda"):
        code, _, err = run_cli(["eval", str(tiny_policy), "--out", str(tmp_path / dev), "--device", dev, *common],
                               capsys)
        assert code == 0, err
    rows = {d: [json.loads(x) for x in (tmp_path / d / "p" / "episodes.jsonl").read_text().splitlines()]
            for d in ("cpu", "cuda")}
    assert [r["success"] for r in rows["cpu"]] == [r["success"] for r in rows["cuda"]]
