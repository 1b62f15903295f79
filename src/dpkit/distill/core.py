"""What every distillation method shares: batches, a stage loop, bookkeeping.

A method supplies a per-batch loss; :func:`run_stage` optimises the student with
AdamW for a number of iterations, with a progress bar, and returns the mean loss
of the last iterations. Batches come from a callable so that tests can feed
synthetic data; :func:`store_batches` builds it from the teacher's training store
(normalised with the teacher's statistics, centre-cropped images).
"""

from __future__ import annotations

import copy
from typing import Callable

import numpy as np
import torch

from dpkit.policy.diffusion import DiffusionModel

Batch = tuple[dict[str, torch.Tensor], torch.Tensor, torch.Tensor]
BatchFn = Callable[[int, torch.Generator], Batch]


def step_generator(seed: int, stage: int, step: int) -> torch.Generator:
    return torch.Generator().manual_seed(int(np.random.SeedSequence([seed, stage, step]).generate_state(1)[0]))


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
    noise = torch.randn(x0.shape, generator=generator)
    a = model._bcast(model.alpha_bar(t), x0)
    return a.sqrt() * x0 + (1 - a).sqrt() * noise, noise


def run_stage(student: DiffusionModel, loss_fn, batches: BatchFn, iterations: int, lr: float,
              weight_decay: float, seed: int, stage: int, desc: str, progress: bool,
              after_step: Callable[[], None] | None = None) -> float:
    """Optimise ``student`` on ``loss_fn(images, low, actions, generator)``; mean loss of the last 10 %."""
    from tqdm import tqdm

    student.train()
    params = [p for p in student.parameters() if p.requires_grad]
    opt = torch.optim.AdamW(params, lr=lr, weight_decay=weight_decay, betas=(0.95, 0.999))
    losses = []
    bar = tqdm(range(iterations), desc=desc, unit="it", disable=not progress, leave=False)
    for step in bar:
        g = step_generator(seed, stage, step)
        images, low, actions = batches(step, g)
        loss = loss_fn(images, low, actions, g)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if after_step is not None:
            after_step()
        losses.append(float(loss.detach()))
        if step % 10 == 0:
            bar.set_postfix(loss=f"{losses[-1]:.5f}")
    bar.close()
    student.eval()
    tail = losses[-max(1, len(losses) // 10):]
    return float(np.mean(tail))
