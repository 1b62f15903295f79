"""Progressive distillation (Salimans & Ho 2022; the thesis's "3a-1", docs/distillation.md).

Each stage halves the number of sampling steps: a student with N steps learns to
do in one DDIM step what the current teacher does in two. For a student step
t -> t'' (a point of the N-step grid and the next one), the teacher takes
t -> t' -> t'' on the 2N-step grid, giving z''. The student's DDIM step from z_t
lands on z'' exactly when it predicts

    x~ = (z'' - (sigma''/sigma) z_t) / (alpha'' - (sigma''/sigma) alpha)     (S&H eq. 8)

which is its regression target, weighted by one of V1-V4 (docs/design.md).

An explicit ``chain`` of step counts (the seed's Alg. 1 halves 100 with floor:
100, 50, 25, 12, 6, 3, 1) need not halve exactly. Then a student step t -> t''
targets the teacher's own DDIM path from z_t through the teacher's grid points
strictly between t and t'', ending on t'' (:func:`stage_paths`): 2 or 3 teacher
steps for 25 -> 12, 3 for 3 -> 1, and exactly the two-step target above
whenever a stage halves. Where the grids do not meet, the teacher's first (or
last) step is a partial one and starts from a student point off its own grid.

An eps-prediction teacher (dpkit's default) is distilled into a sample-space (or
v-space) student this way: the student starts as a copy of the teacher's weights
with its output re-interpreted as x0 (or v); the teacher's own x0 is only ever
used inside its DDIM steps (clipped to [-1, 1] as in sampling), never as a target
at high noise where eps -> x0 is unstable (alpha_99 ~ 5e-4 for squaredcos_cap_v2).
The first stage, which must also learn the new output meaning, runs
``first_stage_factor`` times longer.
"""

from __future__ import annotations

import copy
import math

import torch

from dpkit.config import DpkitError
from dpkit.distill.config import DistillConfig
from dpkit.distill.core import frozen_copy, noised, run_stage
from dpkit.policy.diffusion import DiffusionModel


def halving_chain(start: int, final: int) -> list[int]:
    """Student step counts, e.g. 16 -> [8, 4, 2, 1]. ``start`` must be ``final * 2^k``:
    then every student grid point is a teacher grid point and each student step
    spans exactly two teacher steps."""
    chain, n = [], start
    while n > final:
        n //= 2
        chain.append(n)
    return chain


def step_chain(cfg: DistillConfig) -> list[int]:
    """The chain's sampler steps, the teacher's first: ``cfg.chain``, or ``start_steps``
    halved down to ``final_steps`` (16, 1 -> [16, 8, 4, 2, 1])."""
    return list(cfg.chain) if cfg.chain else [cfg.start_steps] + halving_chain(cfg.start_steps, cfg.final_steps)


def stage_grids(model: DiffusionModel, n: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """For an N-step student: its timesteps t_k, the teacher's midpoints t'_k and the ends t''_k."""
    fine = model.grid(2 * n)
    t = torch.tensor(fine[0::2])
    mid = torch.tensor(fine[1::2])
    nxt = torch.tensor(fine[2::2] + [-1])
    return t, mid, nxt


def stage_paths(model: DiffusionModel, n: int, m: int) -> tuple[torch.Tensor, torch.Tensor]:
    """For an N-step student of an M-step teacher: the student's timesteps t_k (N,) and, for
    each, the teacher's DDIM path (N, L): the teacher's grid points strictly between t_k and
    the student's next point t_{k+1} (-1: clean), then t_{k+1}, padded by repeating t_{k+1}
    (no step). M = 2N gives the rows [t'_k, t''_k] of :func:`stage_grids`."""
    student, teacher = model.grid(n) + [-1], model.grid(m) + [-1]
    paths = [[p for p in teacher if lo < p < hi] + [lo] for hi, lo in zip(student, student[1:])]
    width = max(len(p) for p in paths)
    return torch.tensor(student[:-1]), torch.tensor([p + p[-1:] * (width - len(p)) for p in paths])


def _landing_x0(model: DiffusionModel, z: torch.Tensor, z_next: torch.Tensor, t: torch.Tensor,
                t_next: torch.Tensor) -> torch.Tensor:
    """The x0 whose single DDIM step t -> t_next from z lands on z_next (S&H eq. 8)."""
    a_t = model._bcast(model.alpha_bar(t), z)
    a_n = model._bcast(model.alpha_bar(t_next), z)
    ratio = (1 - a_n).sqrt() / (1 - a_t).sqrt()
    return (z_next - ratio * z) / (a_n.sqrt() - ratio * a_t.sqrt())


def two_step_target(teacher: DiffusionModel, cond: torch.Tensor, z: torch.Tensor, t: torch.Tensor,
                    t_mid: torch.Tensor, t_next: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Two teacher DDIM steps t -> t_mid -> t_next from z; returns (x~ target, z_next)."""
    with torch.no_grad():
        z_mid = teacher.ddim_step(teacher.unet(z, t, cond), t, t_mid, z)
        z_next = teacher.ddim_step(teacher.unet(z_mid, t_mid, cond), t_mid, t_next, z_mid)
        target = _landing_x0(teacher, z, z_next, t, t_next)
    return target, z_next


def path_target(teacher: DiffusionModel, cond: torch.Tensor, z: torch.Tensor, t: torch.Tensor,
                path: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Teacher DDIM steps from z at t along each row of ``path`` (B, L; a repeated point is
    no step); returns (x~ target, z at the path's end). Rows [t_mid, t_next]: :func:`two_step_target`."""
    with torch.no_grad():
        x, cur = z, t
        for j in range(path.shape[1]):
            nxt = path[:, j]
            rows = (nxt != cur).nonzero().squeeze(1)
            if len(rows) == len(cur):
                x = teacher.ddim_step(teacher.unet(x, cur, cond), cur, nxt, x)
            elif len(rows):
                x = x.clone()
                x[rows] = teacher.ddim_step(teacher.unet(x[rows], cur[rows], cond[rows]), cur[rows], nxt[rows],
                                            x[rows])
            cur = nxt
        target = _landing_x0(teacher, z, x, t, path[:, -1])
    return target, x


def weighted_loss(student: DiffusionModel, out: torch.Tensor, z: torch.Tensor, t: torch.Tensor,
                  x_target: torch.Tensor, x0_data: torch.Tensor, noise: torch.Tensor, cfg: DistillConfig,
                  prediction_type: str) -> torch.Tensor:
    """V1-V4 (docs/design.md) on a student output ``out`` at (z, t)."""
    x_hat = student.to_x0(out, z, t, prediction_type)
    a = student._bcast(student.alpha_bar(t), z)
    snr = a / (1 - a)
    if cfg.loss == "V1":          # truncated SNR: max(SNR, 1) * |x - x^|^2
        return (snr.clamp(min=1.0) * (x_hat - x_target) ** 2).mean()
    if cfg.loss == "V2":          # SNR + 1: the v-loss
        return ((snr + 1.0) * (x_hat - x_target) ** 2).mean()
    tau = cfg.temperature
    if cfg.loss == "V4":          # sample space: hard (data) + soft (teacher) / temperature
        return cfg.hard_weight * ((x_hat - x0_data) ** 2).mean() + \
            cfg.soft_weight * (((x_hat - x_target) / tau) ** 2).mean()
    # V3: eps space, hard (true noise) + soft (teacher's implied eps) / temperature
    eps_hat = student.to_eps(out, z, t, prediction_type)
    eps_target = (z - a.sqrt() * x_target) / (1 - a).sqrt()
    return cfg.hard_weight * ((eps_hat - noise) ** 2).mean() + \
        cfg.soft_weight * (((eps_hat - eps_target) / tau) ** 2).mean()


def student_prediction(choice: str, teacher: str) -> str:
    """The student's parametrisation: ``choice``, or for ``auto`` the one its teacher's
    weights already fit (v for an epsilon teacher, docs/distillation.md; sample for sample)."""
    if choice != "auto":
        return choice
    return "v_prediction" if teacher == "epsilon" else teacher


def make_student(teacher: DiffusionModel, prediction_type: str, final_tanh: bool) -> DiffusionModel:
    cfg = copy.deepcopy(teacher.cfg)
    cfg.diffusion.prediction_type = prediction_type
    cfg.unet.final_tanh = final_tanh and prediction_type == "sample"
    student = DiffusionModel(cfg, teacher.encoder.lowdim_dim, teacher.action_dim)
    student.load_state_dict(teacher.state_dict())
    return student.to(next(teacher.parameters()).device)


def progressive(teacher: DiffusionModel, batches, iters_per_stage: int, cfg: DistillConfig,
                log=print, on_stage=None) -> tuple[DiffusionModel, list[dict]]:
    """Run the chain (:func:`step_chain`); returns the final student and one record per stage.
    ``on_stage(student, steps, record)`` is called after every stage (to keep e.g. the
    2-step student of a chain that goes on to 1)."""
    pt = student_prediction(cfg.student_prediction, teacher.cfg.diffusion.prediction_type)
    student = make_student(teacher, pt, cfg.final_tanh)
    current = frozen_copy(teacher)
    records = []
    steps = step_chain(cfg)
    if steps[0] > student.cfg.diffusion.num_train_timesteps:
        raise DpkitError(f"the chain starts at {steps[0]} steps, more than the teacher's "
                         f"{student.cfg.diffusion.num_train_timesteps} training timesteps")
    for s, (m, n) in enumerate(zip(steps, steps[1:])):
        grid_t, path = stage_paths(student, n, m)
        path = path.to(next(student.parameters()).device)

        def loss_fn(images, low, x0, g, current=current, grid_t=grid_t, path=path):
            k = torch.randint(0, len(grid_t), (x0.shape[0],), generator=g)
            t, k = grid_t[k].to(x0.device), k.to(x0.device)
            z, noise = noised(student, x0, t, g)
            with torch.no_grad():
                cond_t = current.encode(images, low)
            target, _ = path_target(current, cond_t, z, t, path[k])
            out = student.unet(z, t, student.encode(images, low))
            return weighted_loss(student, out, z, t, target, x0, noise, cfg, pt)

        iters = int(math.ceil(iters_per_stage * (cfg.first_stage_factor if s == 0 else 1.0)))
        loss = run_stage(student, loss_fn, batches, iters, cfg.lr, cfg.weight_decay, cfg.seed, s,
                         f"progressive {m}->{n}", cfg.progress, ema=cfg.ema, lr_schedule=cfg.lr_schedule)
        records.append({"stage": s, "teacher_steps": m, "student_steps": n, "iterations": iters, "loss": loss})
        log(f"  stage {s}: {m} -> {n} steps, {iters} iterations, loss {loss:.5f}")
        if on_stage is not None:
            on_stage(student, n, records[-1])
        current = frozen_copy(student)
    return student, records
