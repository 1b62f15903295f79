"""What every distillation method shares: batches, a stage loop, bookkeeping.

A method supplies a per-batch loss; :func:`run_stage` optimises the student with
AdamW for a number of iterations, with a progress bar, and returns the mean loss
of the last iterations. Batches come from a callable so that tests can feed
synthetic data; :func:`store_batches` builds it from the teacher's training store
(normalised with the teacher's statistics, centre-cropped images).
"""

from __future__ import annotations

import copy
import math
from typing import Callable

import numpy as np
import torch

from dpkit import seeding
from dpkit.policy.diffusion import DiffusionModel

Batch = tuple[dict[str, torch.Tensor], torch.Tensor, torch.Tensor]
BatchFn = Callable[[int, torch.Generator], Batch]


def store_batches(data, normalizer, batch_size: int, seed: int) -> tuple[BatchFn, int]:
    """(batch function, windows per epoch) over a PolicyData's training windows."""
    windows = data.train_windows
    n = len(windows)
    per_epoch = max(1, n // batch_size)

    def batches(step: int, generator: torch.Generator) -> Batch:
        epoch, b = divmod(step, per_epoch)
        perm = np.random.default_rng([seed, 99, epoch]).permutation(n)
        ids = perm[b * batch_size:(b + 1) * batch_size] if n >= batch_size else np.resize(perm, batch_size)
        return data.batch(windows[ids], normalizer)

    return batches, per_epoch


def frozen_copy(model: DiffusionModel) -> DiffusionModel:
    teacher = copy.deepcopy(model).eval()
    for p in teacher.parameters():
        p.requires_grad_(False)
    return teacher


def noised(model: DiffusionModel, x0: torch.Tensor, t: torch.Tensor, generator) -> tuple[torch.Tensor, torch.Tensor]:
    noise = torch.randn(x0.shape, generator=generator).to(x0.device)   # drawn on the CPU: the same on every device
    a = model._bcast(model.alpha_bar(t), x0)
    return a.sqrt() * x0 + (1 - a).sqrt() * noise, noise


class WeightAverage:
    """Exponential moving average of a model's float tensors with the warm-up of the
    teacher's training (decay ``1 - (1 + k)^-power``, capped at ``max_decay``), as
    diffusers' EMAModel; :meth:`copy_to` writes the average into the model."""

    def __init__(self, model: torch.nn.Module, max_decay: float = 0.9999, power: float = 0.75):
        self.max_decay, self.power, self.count = max_decay, power, 0
        self.shadow = {k: v.detach().clone() for k, v in model.state_dict().items() if v.is_floating_point()}

    @torch.no_grad()
    def update(self, model: torch.nn.Module) -> None:
        self.count += 1
        decay = min(self.max_decay, 1.0 - (1.0 + self.count) ** -self.power)
        for k, v in model.state_dict().items():
            if k in self.shadow:
                self.shadow[k].lerp_(v.detach(), 1.0 - decay)

    @torch.no_grad()
    def copy_to(self, model: torch.nn.Module) -> None:
        state = model.state_dict()
        for k, v in self.shadow.items():
            state[k].copy_(v)


def run_stage(student: DiffusionModel, loss_fn, batches: BatchFn, iterations: int, lr: float,
              weight_decay: float, seed: int, stage: int, desc: str, progress: bool,
              after_step: Callable[[], None] | None = None, ema: float = 0.0,
              lr_schedule: str = "constant") -> float:
    """Optimise ``student`` on ``loss_fn(images, low, actions, generator)``; mean loss of the last 10 %.

    ``ema`` > 0 keeps a moving average of the weights (warm-up as in training, capped at
    ``ema``) and leaves it in ``student`` at the end: the stage's result is the average,
    as the teacher's inference weights are. ``lr_schedule`` 'cosine' decays the rate to 0
    over the stage."""
    from tqdm import tqdm

    student.train()
    params = [p for p in student.parameters() if p.requires_grad]
    opt = torch.optim.AdamW(params, lr=lr, weight_decay=weight_decay, betas=(0.95, 0.999))
    sched = None
    if lr_schedule == "cosine":
        sched = torch.optim.lr_scheduler.LambdaLR(
            opt, lambda k: 0.5 * (1.0 + math.cos(math.pi * min(k, iterations) / max(1, iterations))))
    elif lr_schedule != "constant":
        raise ValueError(f"unknown lr schedule '{lr_schedule}' (constant | cosine)")
    average = WeightAverage(student, max_decay=ema) if ema > 0 else None
    losses = []
    bar = tqdm(range(iterations), desc=desc, unit="it", disable=not progress, leave=False)
    for step in bar:
        g = seeding.generator(seed, stage, step)
        images, low, actions = batches(step, g)
        loss = loss_fn(images, low, actions, g)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if sched is not None:
            sched.step()
        if average is not None:
            average.update(student)
        if after_step is not None:
            after_step()
        losses.append(float(loss.detach()))
        if step % 10 == 0:
            bar.set_postfix(loss=f"{losses[-1]:.5f}")
    bar.close()
    if average is not None:
        average.copy_to(student)
    student.eval()
    tail = losses[-max(1, len(losses) // 10):]
    return float(np.mean(tail))
