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


def test_train_distill_and_quickstart_refuse_a_device_this_machine_lacks(tmp_path, tiny_policy, tiny_store, capsys):
    bad = "cuda" if not torch.cuda.is_available() else "cuda:99"
    for argv in (["train", "--data", str(tiny_store), "--out", str(tmp_path / "t"), "--device", bad],
                 ["distill", str(tiny_policy), "--out", str(tmp_path / "d"), "--device", bad],
                 ["quickstart", "--out", str(tmp_path / "q"), "--device", bad]):
        code, _, err = run_cli(argv, capsys)
        assert code == 2 and "GPU" in err and len(err.strip().splitlines()) == 1, (argv, err)
    assert not any((tmp_path / d).exists() for d in ("t", "d", "q"))         # refused before anything is written
    code, _, err = run_cli(["distill", str(tiny_policy), "--out", str(tmp_path / "d"), "--device", "tpu"], capsys)
    assert code == 2 and "unknown device" in err


def test_train_on_cpu_asks_accelerate_for_the_cpu():
    from dpkit.policy.train import _accelerate_options
    assert _accelerate_options("cpu") == {"cpu": True}
    assert _accelerate_options("auto") == {}          # one process: Accelerate's own choice


def test_distill_on_cpu_is_the_default_student(tmp_path, tiny_policy, capsys):
    from safetensors.torch import load_file
    outs = []
    for dev in ("auto", "cpu"):
        out = tmp_path / dev
        code, _, err = run_cli(["distill", str(tiny_policy), "--out", str(out), "--steps_per_stage", "2",
                                "--start_steps", "4", "--progress", "false", "--device", dev], capsys)
        assert code == 0, err
        outs.append(load_file(str(out / "policy" / "policy.safetensors")))
    if resolve_device("auto").type != "cpu":
        pytest.skip("auto is a GPU here: compared in the GPU test")
    assert outs[0].keys() == outs[1].keys() and all(torch.equal(outs[0][k], outs[1][k]) for k in outs[0])


@cuda
def test_distill_on_the_gpu_follows_the_cpu(tmp_path, tiny_policy, capsys):
    import json
    losses = {}
    for dev in ("cpu", "cuda"):
        out = tmp_path / dev
        code, _, err = run_cli(["distill", str(tiny_policy), "--out", str(out), "--steps_per_stage", "3",
                                "--start_steps", "4", "--progress", "false", "--device", dev], capsys)
        assert code == 0, err
        losses[dev] = json.loads((out / "policy" / "policy.json").read_text())["distillation"]["final_loss"]
        assert load_diffusion_policy(out).device == torch.device("cpu")        # saved from the GPU, loads anywhere
    assert abs(losses["cpu"] - losses["cuda"]) < 1e-2 * max(1.0, abs(losses["cpu"]))


@cuda
def test_train_on_the_gpu_writes_a_cpu_loadable_policy(tmp_path, tiny_store, capsys):
    from conftest import SMALL_POLICY
    code, _, err = run_cli(["train", "--data", str(tiny_store), "--out", str(tmp_path / "t"), "--device", "cuda",
                            "--train.steps", "4", "--train.ckpt_every", "4", "--train.val_every", "4",
                            *SMALL_POLICY], capsys)
    assert code == 0, err
    p = load_diffusion_policy(tmp_path / "t")
    assert p.predict_chunk(_obs(p), steps=2, generators=_gens(3)).shape[0] == 3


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


@pytest.mark.parametrize("precision,sampler", [("bf16", "ddim"), ("fp16", "ddim"), ("bf16", "dpmsolver"),
                                               ("bf16", "ddpm"), ("bf16", "consistency")])
def test_mixed_precision_chunks_stay_float32_and_near_fp32(tiny_policy, precision, sampler):
    p = load_diffusion_policy(tiny_policy, sampler=sampler)
    a = p.predict_chunk(_obs(p), steps=2, generators=_gens(3))
    b = p.set_precision(precision).predict_chunk(_obs(p), steps=2, generators=_gens(3))
    assert p.precision == precision and b.dtype == np.float32 and b.shape == a.shape
    span = float(np.ptp(a)) or 1.0
    assert np.isfinite(b).all() and np.abs(a - b).max() < 0.1 * span
    assert not np.array_equal(a, b)              # it did run at the lower precision
    assert np.array_equal(p.set_precision("fp32").predict_chunk(_obs(p), steps=2, generators=_gens(3)), a)


def test_precision_names_are_checked_and_fp32_only_kinds_refuse(tmp_path, tiny_policy, capsys):
    with pytest.raises(DpkitError, match="unknown precision"):
        load_diffusion_policy(tiny_policy).set_precision("int8")

    class Fixed(Policy):
        pass
    assert Fixed().set_precision("fp32").__class__ is Fixed
    with pytest.raises(DpkitError, match="fp32 only"):
        Fixed().set_precision("bf16")
    code, _, err = run_cli(["eval", str(tiny_policy), "--out", str(tmp_path / "e"), "--precision", "fp8"], capsys)
    assert code == 2 and "unknown precision" in err and len(err.strip().splitlines()) == 1


def test_eval_records_its_device_and_precision(tmp_path, tiny_policy, capsys):
    import json
    code, _, err = run_cli(["eval", str(tiny_policy), "--out", str(tmp_path / "e"), "--episodes", "1",
                            "--workers", "0", "--steps", "1", "--progress", "false", "--plots", "false",
                            "--names", "p", "--precision", "bf16", "--device", "cpu"], capsys)
    assert code == 0, err
    s = json.loads((tmp_path / "e" / "summary.json").read_text())["policies"][0]
    assert (s["device"], s["precision"]) == ("cpu", "bf16")


@pytest.mark.slow
def test_the_compile_engine_gives_eager_chunks_and_keeps_the_weight_names(tmp_path, tiny_policy):
    eager = load_diffusion_policy(tiny_policy)
    comp = load_diffusion_policy(tiny_policy).set_engine("compile")
    for n in (1, 3):                     # two batch sizes: dynamic shapes, no wrong reuse
        a = eager.predict_chunk(_obs(eager, n), steps=2, generators=_gens(n))
        b = comp.predict_chunk(_obs(comp, n), steps=2, generators=_gens(n))
        assert np.abs(a - b).max() < 1e-4
    comp.save(tmp_path / "c")
    assert set(load_diffusion_policy(tmp_path / "c").model.state_dict()) == set(eager.model.state_dict())
    with pytest.raises(DpkitError, match="load it anew"):
        comp.set_engine("eager")


def test_engine_names_are_checked(tmp_path, tiny_policy, capsys):
    class Fixed(Policy):
        pass
    with pytest.raises(DpkitError, match="eagerly only"):
        Fixed().set_engine("compile")
    code, _, err = run_cli(["eval", str(tiny_policy), "--out", str(tmp_path / "e"), "--engine", "onnx"], capsys)
    assert code == 2 and "unknown engine" in err and "export-policy" in err


def test_an_adaptive_policy_moves_and_casts_its_base_and_prober(tiny_policy):
    from dpkit.adapt.adaptive import AdaptiveConfig, AdaptivePolicy
    base, prober = load_diffusion_policy(tiny_policy), load_diffusion_policy(tiny_policy)
    pol = AdaptivePolicy(base, AdaptiveConfig(source="confidence", base_steps=1, max_steps=3), prober=prober)
    assert pol.to("cpu") is pol and pol.base is base and pol.prober is prober
    pol.set_precision("bf16")
    assert base.precision == prober.precision == "bf16"
    alone = AdaptivePolicy(base, AdaptiveConfig(source="confidence", base_steps=1, max_steps=3))
    assert alone.to("cpu").prober is alone.base


def test_the_ddpm_samplers_grids_and_their_seeded_noise(tiny_policy):
    """ddpm runs diffusers' leading grid (t = 90 ... 0 at K = 10), ddpm_trailing the trailing
    one of ddim (99 ... 9; K = 1 starts from pure noise at t = 99, so its one step is ddim's);
    both draw their step noise from the rows' generators: the same seeds, the same chunks."""
    p = load_diffusion_policy(tiny_policy)
    ddpm, trailing = p.model.scheduler("ddpm"), p.model.scheduler("ddpm_trailing")
    ddpm.set_timesteps(10)
    trailing.set_timesteps(10)
    assert [int(t) for t in ddpm.timesteps] == list(range(90, -1, -10))
    assert [int(t) for t in trailing.timesteps] == list(range(99, 0, -10))
    leading = p.model.scheduler("ddim_leading")
    leading.set_timesteps(10)
    assert [int(t) for t in leading.timesteps] == list(range(90, -1, -10))
    obs = _obs(p)
    k1 = {s: p.predict_chunk(obs, steps=1, generators=_gens(3), sampler=s) for s in ("ddim", "ddpm_trailing")}
    assert np.abs(k1["ddim"] - k1["ddpm_trailing"]).max() < 1e-5
    for s in ("ddpm", "ddpm_trailing"):
        a = p.predict_chunk(obs, steps=10, generators=_gens(3), sampler=s)
        b = p.predict_chunk(obs, steps=10, generators=_gens(3), sampler=s)
        c = p.predict_chunk(obs, steps=10, generators=[torch.Generator().manual_seed(99 + i) for i in range(3)],
                            sampler=s)
        assert np.array_equal(a, b) and np.abs(a - c).max() > 1e-4, s
