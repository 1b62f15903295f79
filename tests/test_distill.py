"""Distillation: exact progressive targets, and mode coverage on a toy bimodal task."""

import copy

import numpy as np
import pytest
import torch
from diffusers import DDIMScheduler

from conftest import load_repo_script
from dpkit.config import DpkitError, from_dict, parse_args
from dpkit.distill.config import DistillConfig
from dpkit.distill.consistency import consistency_distill
from dpkit.distill.core import run_stage
from dpkit.distill.progressive import (halving_chain, path_target, progressive, stage_grids, stage_paths, step_chain,
                                       two_step_target)
from dpkit.distill.run import student_sampling
from dpkit.distill.temperature import temperature_schedule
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


SEED_CHAIN = [100, 50, 25, 12, 6, 3, 1]          # the seed's Alg. 1: 100 halved with floor


def test_explicit_chain_stage_paths():
    assert step_chain(DistillConfig()) == [16, 8, 4, 2, 1]
    assert step_chain(DistillConfig(chain=SEED_CHAIN, start_steps=16)) == SEED_CHAIN
    model = toy_model()
    for n in (50, 25, 6, 3):                      # the stages that halve: the two-step grids
        t, path = stage_paths(model, n, 2 * n)
        t2, mid, nxt = stage_grids(model, n)
        assert torch.equal(t, t2) and torch.equal(path, torch.stack([mid, nxt], dim=1))
    # 25 -> 12: the student's 12-point grid is not on the teacher's (99, 95, ..., 3); each
    # student step follows the teacher's grid points in between, then lands on its own next point.
    t, path = stage_paths(model, 12, 25)
    assert t.tolist() == [99, 91, 82, 74, 66, 57, 49, 41, 32, 24, 16, 7]
    assert path.tolist()[:3] == [[95, 91, 91], [87, 83, 82], [79, 75, 74]]
    assert path.tolist()[-1] == [3, -1, -1]
    # 3 -> 1: the single student step spans all three teacher steps.
    t, path = stage_paths(model, 1, 3)
    assert t.tolist() == [99] and path.tolist() == [[66, 32, -1]]


def test_path_target_is_the_teachers_ddim_path():
    teacher = toy_model()
    for p in teacher.parameters():
        p.data.normal_(0, 0.05)
    cond = torch.randn(6, teacher.encoder.step_dim * 2)
    z = torch.randn(6, 4, 2)
    # a halving stage: exactly the two-step target
    t, path = stage_paths(teacher, 5, 10)
    t2, mid, nxt = stage_grids(teacher, 5)
    k = torch.tensor([0, 1, 2, 3, 4, 4])
    assert all(torch.equal(a, b) for a, b in zip(path_target(teacher, cond, z, t[k], path[k]),
                                                 two_step_target(teacher, cond, z, t2[k], mid[k], nxt[k])))
    # 25 -> 12: rows with two and with three teacher steps; z_end is the teacher's steps one by one,
    # and one student DDIM step predicting the target lands on it.
    t, path = stage_paths(teacher, 12, 25)
    k = torch.tensor([0, 1, 2, 6, 10, 11])
    target, z_end = path_target(teacher, cond, z, t[k], path[k])
    for row in range(6):
        x, cur = z[row:row + 1], t[k[row]].view(1)
        for nxt_t in dict.fromkeys(path[k[row]].tolist()):
            nxt_t = torch.tensor([nxt_t])
            x = teacher.ddim_step(teacher.unet(x, cur, cond[row:row + 1]), cur, nxt_t, x)
            cur = nxt_t
        assert torch.allclose(x, z_end[row:row + 1], atol=1e-5), row
    student = toy_model(prediction_type="sample", clip_sample=False)
    assert torch.allclose(student.ddim_step(target, t[k], path[k, -1], z), z_end, atol=1e-4)


@pytest.mark.parametrize("changes, message", [
    ({"chain": [100]}, "chain needs the teacher's steps and a student's"),
    ({"chain": [100, 50, 50, 1]}, "chain must be positive step counts falling"),
    ({"chain": [100, 0]}, "chain must be positive step counts falling"),
    ({"chain": [12, 25]}, "chain must be positive step counts falling"),
    ({"start_steps": 12}, "start_steps = final_steps \\* 2\\^k"),
    ({"temperature_from": 2}, "temperature_from must be 0 or 1"),
    ({"temperature_from": -1}, "temperature_from must be 0 or 1"),
])
def test_chain_and_temperature_numbering_are_validated(changes, message):
    cfg = DistillConfig(teacher="x", out="y", **changes)
    with pytest.raises(DpkitError, match=message) as err:
        cfg.validate()
    assert "\n" not in str(err.value)
    DistillConfig(teacher="x", out="y", start_steps=12, chain=SEED_CHAIN).validate()   # a chain replaces them


def test_chain_longer_than_the_teachers_timesteps_is_refused():
    cfg = DistillConfig(teacher="x", out="y", chain=[200, 100], progress=False)
    with pytest.raises(DpkitError, match="more than the teacher's 100 training timesteps"):
        progressive(toy_model(), toy_batches, 1, cfg, log=lambda *a: None)


@pytest.mark.parametrize("start, scale, expected", [
    (0, True, [2.0, 1.0, 2 / 3]),                 # dpkit's numbering: T_init first
    (1, True, [1.0, 2 / 3, 0.5]),                 # the seed's Algorithm 2: s = 1..S
    (0, False, [2.0, 2.0, 2.0]),                  # "Dest1": held at T_init
    (1, False, [2.0, 2.0, 2.0]),
])
def test_temperature_schedule_numbering(start, scale, expected):
    cfg = DistillConfig(method="temperature", t_init=2.0, stages=3, temperature_from=start, scale_temperature=scale)
    stages = temperature_schedule(cfg, 7)
    assert [s.temperature for s in stages] == pytest.approx(expected)
    assert all(s.steps == 7 for s in stages)


def _recipe(name: str) -> DistillConfig:
    from pathlib import Path
    path = Path(__file__).resolve().parents[1] / "experiments" / name
    cfg = parse_args(DistillConfig, ["teacher.ckpt", "--out", "o", "--config", str(path)], positional="teacher")
    cfg.validate()
    return cfg


def test_seed_recipes_load_and_validate():
    from pathlib import Path
    for path in sorted((Path(__file__).resolve().parents[1] / "experiments").glob("distill-*.yaml")):
        _recipe(path.name)
    pd = _recipe("distill-progressive-seed.yaml")
    assert step_chain(pd) == SEED_CHAIN and len(SEED_CHAIN) - 1 == 6        # steps-3 after five stages
    assert (pd.student_prediction, pd.loss, pd.hard_weight, pd.soft_weight) == ("sample", "V4", 0.2, 0.8)
    assert (pd.epochs_per_stage, pd.first_stage_factor, pd.ema) == (15, 1.0, 0.0)
    assert student_sampling(pd) == ("ddim_grid", 1)
    ours, seed = _recipe("distill-temperature.yaml"), _recipe("distill-temperature-seed.yaml")
    assert [s.temperature for s in temperature_schedule(ours, 1)] == pytest.approx([2.0, 1.0, 2 / 3])
    assert [s.temperature for s in temperature_schedule(seed, 1)] == pytest.approx([1.0, 2 / 3, 0.5])


def test_two_stage_distillation_on_a_chain_that_does_not_halve():
    cfg = DistillConfig(teacher="x", out="y", chain=[6, 4, 1], student_prediction="sample", loss="V4",
                        hard_weight=0.2, soft_weight=0.8, first_stage_factor=1.0, ema=0.0, lr=1e-3, progress=False)
    cfg.validate()
    seen = []
    student, records = progressive(toy_model(), lambda step, g: toy_batches(step, g, b=32), 10, cfg,
                                   log=lambda *a: None, on_stage=lambda m, n, r: seen.append((n, r["teacher_steps"])))
    assert [(r["teacher_steps"], r["student_steps"], r["iterations"]) for r in records] == [(6, 4, 10), (4, 1, 10)]
    assert seen == [(4, 6), (1, 4)] and all(np.isfinite(r["loss"]) for r in records)
    assert student_sampling(cfg) == ("ddim_grid", 1)
    x = _samples(student, 1, "ddim_grid", n=8)
    assert x.shape == (8, 4, 2) and torch.isfinite(x).all()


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
    ["--method", "progressive", "--chain", "6,4,1", "--student_prediction", "sample", "--loss", "V4"],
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
