"""Distillation: exact progressive targets, and mode coverage on a toy bimodal task."""

import copy

import numpy as np
import pytest
import torch
from diffusers import DDIMScheduler

from conftest import load_repo_script
from dpkit.config import from_dict
from dpkit.distill.config import DistillConfig
from dpkit.distill.consistency import consistency_distill
from dpkit.distill.core import run_stage
from dpkit.distill.progressive import halving_chain, progressive, stage_grids, two_step_target
from dpkit.policy.config import PolicyConfig
from dpkit.policy.diffusion import DiffusionModel

TOY = {"obs": ["state"], "horizon": 4, "n_obs_steps": 2, "n_action_steps": 2,
       "unet": {"down_dims": [32, 64], "kernel_size": 3, "n_groups": 8, "step_embed_dim": 32},
       "diffusion": {"prediction_type": "epsilon"}}
MODES = np.array([[0.7, 0.7], [-0.7, -0.7]])


def toy_model(**diffusion) -> DiffusionModel:
    d = copy.deepcopy(TOY)
    d["diffusion"].update(diffusion)
    torch.manual_seed(0)
    return DiffusionModel(from_dict(PolicyConfig, d), lowdim_dim=2, action_dim=2)


def toy_batches(step, g, b=128):
    """Each chunk is one of two modes, constant over the horizon; the observation is constant."""
    mode = torch.randint(0, 2, (b,), generator=g)
    x0 = torch.as_tensor(MODES, dtype=torch.float32)[mode][:, None, :].expand(b, 4, 2)
    x0 = x0 + 0.03 * torch.randn((b, 4, 2), generator=g)
    return {}, torch.zeros(b, 2, 2), x0


def coverage(samples: torch.Tensor) -> tuple[float, float]:
    """(share of chunks within 0.2 of a mode, share of the rarer mode among those)."""
    s = samples.mean(dim=1).numpy()                       # (N, 2)
    d = np.abs(s[:, None, :] - MODES[None]).max(axis=2)  # (N, 2 modes)
    near = d.min(axis=1) < 0.2
    which = d.argmin(axis=1)[near]
    if not near.any():
        return 0.0, 0.0
    return float(near.mean()), float(min((which == 0).mean(), (which == 1).mean()))


def test_halving_chain_and_grids():
    assert halving_chain(16, 1) == [8, 4, 2, 1]
    model = toy_model()
    t, mid, nxt = stage_grids(model, 2)
    assert t.tolist() == [99, 49] and mid.tolist() == [74, 24] and nxt.tolist() == [49, -1]


def test_progressive_target_is_two_teacher_ddim_steps():
    teacher = toy_model()
    for p in teacher.parameters():
        p.data.normal_(0, 0.05)                          # any network: the identity is exact
    cond = torch.randn(6, teacher.encoder.step_dim * 2)
    n = 5                                                 # student 5 steps, teacher 10 (divides T)
    t_grid, mid, nxt = stage_grids(teacher, n)
    k = torch.tensor([0, 1, 2, 3, 4, 4])
    z = torch.randn(6, 4, 2)
    target, z_next = two_step_target(teacher, cond, z, t_grid[k], mid[k], nxt[k])
    # (a) z_next is what diffusers' DDIM gives for two steps of the 10-step sampler.
    sched = DDIMScheduler(num_train_timesteps=100, beta_schedule="squaredcos_cap_v2", clip_sample=True,
                          set_alpha_to_one=True, steps_offset=0, timestep_spacing="trailing",
                          prediction_type="epsilon")
    sched.set_timesteps(10)
    for row in range(6):
        x = z[row:row + 1]
        start = list(sched.timesteps).index(int(t_grid[k[row]]))
        for tt in sched.timesteps[start:start + 2]:
            x = sched.step(teacher.unet(x, tt.expand(1), cond[row:row + 1]), tt, x).prev_sample
        assert torch.allclose(x, z_next[row:row + 1], atol=1e-5), row
    # (b) one student DDIM step predicting the target lands exactly on z_next.
    student = toy_model(prediction_type="sample", clip_sample=False)
    step = student.ddim_step(target, t_grid[k], nxt[k], z)
    assert torch.allclose(step, z_next, atol=1e-4)


@pytest.fixture(scope="module")
def toy_teacher():
    model = toy_model()
    run_stage(model, lambda im, lo, x0, g: model.loss(im, lo, x0, generator=g), toy_batches, 800,
              lr=3e-3, weight_decay=0.0, seed=0, stage=0, desc="toy teacher", progress=False)
    return model


@torch.no_grad()
def _samples(model, steps, sampler, n=256):
    cond = model.encode({}, torch.zeros(n, 2, 2))
    gens = [torch.Generator().manual_seed(i) for i in range(n)]
    return model.sample(cond, steps, sampler=sampler, generators=gens)


@pytest.mark.slow
def test_toy_teacher_is_bimodal_at_many_steps_and_fails_at_one(toy_teacher):
    cov10, rare10 = coverage(_samples(toy_teacher, 10, "ddim"))
    assert cov10 > 0.9 and rare10 > 0.3                  # both modes at 10 steps
    cov1, _ = coverage(_samples(toy_teacher, 1, "ddim"))
    assert cov1 < 0.5                                     # one naive step: off the modes


@pytest.mark.parametrize("prediction, loss", [("sample", "V1"), ("v_prediction", "V2")])
@pytest.mark.slow
def test_progressive_student_keeps_both_modes_at_one_step(toy_teacher, prediction, loss):
    cfg = DistillConfig(teacher="x", out="y", start_steps=8, final_steps=1, loss=loss, lr=1e-3,
                        student_prediction=prediction, first_stage_factor=2.0, progress=False)
    student, records = progressive(toy_teacher, toy_batches, 150, cfg, log=lambda *a: None)
    assert [r["student_steps"] for r in records] == [4, 2, 1]
    cov, rare = coverage(_samples(student, 1, "ddim_grid"))
    naive, _ = coverage(_samples(toy_teacher, 1, "ddim"))
    assert cov > 0.8 and rare > 0.25, (cov, rare)
    assert cov > naive + 0.3


@pytest.mark.slow
def test_consistency_student_keeps_both_modes(toy_teacher):
    cfg = DistillConfig(teacher="x", out="y", method="consistency", lr=1e-3, cd_grid=20, progress=False)
    student, _ = consistency_distill(toy_teacher, toy_batches, 900, cfg, log=lambda *a: None)
    assert student.cfg.diffusion.sigma_data == cfg.sigma_data
    for steps in (1, 3):
        cov, rare = coverage(_samples(student, steps, "consistency"))
        assert cov > 0.8 and rare > 0.25, (steps, cov, rare)


@pytest.mark.parametrize("argv", [
    ["--method", "progressive", "--start_steps", "4", "--loss", "V4", "--hard_weight", "0.2", "--soft_weight", "0.8"],
    ["--method", "consistency"],
    ["--method", "temperature", "--stages", "2"],
    ["--config", "experiments/distill-staged-config1.yaml"],
])
@pytest.mark.slow
def test_distill_cli_students_record_time_and_loss(tiny_policy, tmp_path, capsys, argv):
    import json
    from pathlib import Path

    from conftest import run_cli
    from dpkit.factory import load_policy
    root = Path(__file__).resolve().parents[1]
    argv = [a if not a.startswith("experiments/") else str(root / a) for a in argv]
    out = tmp_path / "student"
    code, text, err = run_cli(["distill", str(tiny_policy), "--out", str(out), "--steps_per_stage", "2",
                               "--progress", "false", *argv], capsys)
    assert code == 0, err
    meta = json.loads((out / "policy" / "policy.json").read_text())
    d = meta["distillation"]
    assert d["seconds"] > 0 and np.isfinite(d["final_loss"]) and d["stages"]
    pol = load_policy(out)
    obs = {"ee_pos": np.zeros((2, 2, 2), np.float32), "cube_pose": np.zeros((2, 2, 3), np.float32)}
    assert pol.predict_chunk(obs).shape == (2, 16, 2)
    diffusion = meta["policy_config"]["diffusion"]          # how it samples: its config, nowhere else
    assert "sampler" not in meta and "default_steps" not in meta
    assert pol.default_steps == diffusion["inference_steps"] and pol.sampler == diffusion["sampler"]
    method = argv[argv.index("--method") + 1] if "--method" in argv else "staged"
    expected = {"progressive": ("ddim_grid", 1), "consistency": ("consistency", 1),
                "temperature": ("ddim_grid", 2), "staged": ("ddim_grid", 2)}[method]
    assert (pol.sampler, pol.default_steps) == expected


def test_weight_average_warms_up_and_caps():
    from dpkit.distill.core import WeightAverage

    lin = torch.nn.Linear(1, 1, bias=False)
    with torch.no_grad():
        lin.weight.fill_(0.0)
    avg = WeightAverage(lin, max_decay=0.6, power=1.0)
    expected = 0.0
    for k, value in enumerate([1.0, 2.0, 3.0, 4.0], start=1):
        with torch.no_grad():
            lin.weight.fill_(value)
        avg.update(lin)
        decay = min(0.6, 1 - 1 / (1 + k))          # 0.5, then capped at 0.6
        expected = decay * expected + (1 - decay) * value
    avg.copy_to(lin)
    assert lin.weight.item() == pytest.approx(expected, rel=1e-6)


@pytest.mark.parametrize("ema, schedule", [(0.0, "cosine"), (0.99, "constant")])
def test_run_stage_ema_and_cosine_shrink_the_last_moves(ema, schedule):
    """With a constant gradient, Adam moves a weight by ~lr per step: a cosine schedule
    halves the total distance, an average of the weights lags behind the raw ones."""

    class Probe(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.w = torch.nn.Parameter(torch.zeros(1))

    def distance(**kwargs):
        m = Probe()
        run_stage(m, lambda im, lo, x0, g: m.w.sum(), lambda s, g: ({}, None, None), 200, 0.01,
                  0.0, 0, 0, "probe", False, **kwargs)
        return -m.w.item()

    raw = distance()
    assert raw == pytest.approx(2.0, rel=0.05)
    shrunk = distance(ema=ema, lr_schedule=schedule)
    assert shrunk < 0.8 * raw
    if schedule == "cosine":
        assert shrunk == pytest.approx(1.0, rel=0.05)


@pytest.mark.slow
def test_open_loop_benchmark_is_deterministic(tiny_policy, tmp_path):
    import json

    mod = load_repo_script("benchmarks/open_loop.py")
    for name in ("a", "b"):
        mod.main([f"{tiny_policy}@2,1", "--windows", "8", "--out", str(tmp_path / f"{name}.json")])
    a, b = (json.loads((tmp_path / f"{n}.json").read_text())["rows"] for n in ("a", "b"))
    assert [r["steps"] for r in a] == [2, 1] and all(r["windows"] == 8 for r in a)
    assert all(np.isfinite(r["mse_chunk"]) and r["mse_chunk"] > 0 for r in a)
    assert a == b
