"""Temperature-scaled distillation (the thesis's "3a-2", docs/distillation.md) and its staged form ("3a-3").

The student is a copy of the teacher in eps space; each stage fine-tunes it on

    L = w_hard |eps - eps_S|^2 + w_soft |eps_T / T_s - eps_S / T_s|^2           (V3)

with the teacher's prediction at the same noisy input and timestep, after which
the student becomes the teacher of the next stage. ``temperature``:
T_s = T_init / (s + 1) for s = 0..S-1, i.e. 2, 1, 0.67 (or T_init throughout: the
seed's "Dest1"); ``temperature_from: 1`` counts s = 1..S as the seed's Algorithm 2
(line 6 and 8) does: 1, 0.67, 0.5. ``staged``:
an explicit list of stages (seed Table 5.3), each with its own temperature,
length, learning rate and ``num_train_timesteps``, the number of points of the
teacher's trailing timestep grid that training draws from (fewer points
concentrate training on the timesteps a few-step sampler visits).

One deliberate difference from the seed's Algorithm 2: the seed feeds the
student timestep t/2 for an input noised at t, which labels the noise level
wrongly; dpkit gives both networks the same t.
"""

from __future__ import annotations

import copy
import math

import torch

from dpkit.distill.config import DistillConfig, StageConfig
from dpkit.distill.core import frozen_copy, noised, run_stage
from dpkit.policy.diffusion import DiffusionModel


def temperature_schedule(cfg: DistillConfig, iters: int) -> list[StageConfig]:
    return [StageConfig(num_train_timesteps=100,
                        temperature=cfg.t_init / (s + 1) if cfg.scale_temperature else cfg.t_init,
                        steps=iters, lr=cfg.lr)
            for s in range(cfg.temperature_from, cfg.temperature_from + cfg.stages)]


def temperature_distill(teacher: DiffusionModel, batches, stages: list[StageConfig], per_epoch: int,
                        cfg: DistillConfig, log=print) -> tuple[DiffusionModel, list[dict]]:
    student = copy.deepcopy(teacher)
    for p in student.parameters():
        p.requires_grad_(True)
    student.cfg = copy.deepcopy(teacher.cfg)
    current = frozen_copy(teacher)
    records = []
    for s, stage in enumerate(stages):
        grid = torch.tensor(student.grid(min(stage.num_train_timesteps, student.cfg.diffusion.num_train_timesteps)))
        tau = stage.temperature

        def loss_fn(images, low, x0, g, current=current, grid=grid, tau=tau):
            t = grid[torch.randint(0, len(grid), (x0.shape[0],), generator=g)].to(x0.device)
            z, noise = noised(student, x0, t, g)
            with torch.no_grad():
                eps_t = current.to_eps(current.unet(z, t, current.encode(images, low)), z, t)
            out = student.unet(z, t, student.encode(images, low))
            eps_s = student.to_eps(out, z, t)
            return cfg.hard_weight * ((eps_s - noise) ** 2).mean() + \
                cfg.soft_weight * (((eps_s - eps_t) / tau) ** 2).mean()

        iters = stage.steps or max(1, int(math.ceil(stage.epochs * cfg.epochs_scale * per_epoch)))
        loss = run_stage(student, loss_fn, batches, iters, stage.lr, cfg.weight_decay, cfg.seed, s,
                         f"{cfg.method} stage {s} T={tau:g}", cfg.progress, ema=cfg.ema,
                         lr_schedule=cfg.lr_schedule)
        records.append({"stage": s, "temperature": tau, "num_train_timesteps": stage.num_train_timesteps,
                        "iterations": iters, "lr": stage.lr, "loss": loss})
        log(f"  stage {s}: T={tau:g}, {stage.num_train_timesteps} timesteps, {iters} iterations, loss {loss:.5f}")
        current = frozen_copy(student)
    return student, records
