"""Consistency distillation (Song et al. 2023) as in Consistency Policy (Prasad et al. 2024).

The student is a consistency function f(z_t, t) -> x0 that is the same all along
each probability-flow ODE trajectory of the teacher. Training draws adjacent
points t_n < t_{n+1} of an N-point grid, noises data to z_{t_{n+1}}, takes one
teacher DDIM (ODE) step to z_{t_n}, and pulls f_theta(z_{t_{n+1}}) towards the EMA
target f_ema(z_{t_n}). The boundary f(z, t_0) = x at the clean end is built in:

    f(z, t) = c_skip(s) * z / alpha_t + c_out(s) * F_theta(z, t),  s = sigma_t / alpha_t,
    c_skip = sd^2 / ((s - s_0)^2 + sd^2),   c_out = sd (s - s_0) / sqrt(sd^2 + s^2)

(EDM/CM coefficients with the VE noise level s of the VP sample; F is the U-Net;
:func:`dpkit.policy.samplers.consistency_fn`). The student samples with the
``consistency`` sampler of :mod:`dpkit.policy.samplers`.
"""

from __future__ import annotations

import copy

import torch

from dpkit.distill.config import DistillConfig
from dpkit.distill.core import frozen_copy, noised, run_stage
from dpkit.policy.diffusion import DiffusionModel
from dpkit.policy.samplers import consistency_fn


def consistency_grid(model: DiffusionModel, points: int) -> torch.Tensor:
    """Ascending timesteps t_0 = 0 < ... < t_{N-1} = T - 1."""
    T = model.cfg.diffusion.num_train_timesteps
    return torch.tensor(sorted({int(round(n * (T - 1) / (points - 1))) for n in range(points)}))


def consistency_distill(teacher: DiffusionModel, batches, iters: int, cfg: DistillConfig,
                        log=print) -> tuple[DiffusionModel, list[dict]]:
    student = copy.deepcopy(teacher)
    student.cfg = copy.deepcopy(teacher.cfg)
    student.cfg.diffusion.prediction_type = "sample"
    student.cfg.diffusion.sigma_data = cfg.sigma_data     # part of the parametrisation, like the above
    for p in student.parameters():
        p.requires_grad_(True)
    target = frozen_copy(student)
    current = frozen_copy(teacher)
    grid = consistency_grid(student, cfg.cd_grid)
    sd = cfg.sigma_data

    def loss_fn(images, low, x0, g):
        n = torch.randint(0, len(grid) - 1, (x0.shape[0],), generator=g)
        t_hi, t_lo = grid[n + 1].to(x0.device), grid[n].to(x0.device)
        z_hi, _ = noised(student, x0, t_hi, g)
        with torch.no_grad():
            cond_t = current.encode(images, low)
            z_lo = current.ddim_step(current.unet(z_hi, t_hi, cond_t), t_hi, t_lo, z_hi)
            goal = consistency_fn(target, z_lo, t_lo, target.encode(images, low), sd)
        pred = consistency_fn(student, z_hi, t_hi, student.encode(images, low), sd)
        loss = ((pred - goal) ** 2).mean()
        if cfg.hard_weight and cfg.loss == "V4":
            loss = loss + cfg.hard_weight * ((pred - x0) ** 2).mean()
        return loss

    mu = cfg.cd_ema

    @torch.no_grad()
    def ema_update():
        for pt, ps in zip(target.parameters(), student.parameters()):
            pt.mul_(mu).add_(ps.detach(), alpha=1 - mu)

    loss = run_stage(student, loss_fn, batches, iters, cfg.lr, cfg.weight_decay, cfg.seed, 0,
                     "consistency", cfg.progress, after_step=ema_update, ema=cfg.ema,
                     lr_schedule=cfg.lr_schedule)
    log(f"  consistency: {iters} iterations on a {len(grid)}-point grid, loss {loss:.6f}")
    return student, [{"stage": 0, "iterations": iters, "grid": len(grid), "loss": loss}]
