"""Samplers: how a diffusion model turns noise into an action chunk, chosen by name.

Every sampler has one interface::

    sampler = get_sampler("ddim")
    x = sampler.sample(model, cond, steps, generators)   # normalised actions (B, T, A)
    sampler.nfe(steps)                                     # network evaluations per chunk

``model`` is a :class:`~dpkit.policy.diffusion.DiffusionModel`, ``cond`` its encoded
observations, ``generators`` one torch generator per row (the episode-seeded noise)
or ``None``. Registered here:

``ddim``, ``dpmsolver``
    diffusers' schedulers (deterministic DDIM, DPM-Solver++ 2M) with "trailing" timestep
    spacing (t = 99, 89, ..., 9 for K = 10 of T = 100), so K = 1 starts from pure noise.
``ddpm``
    diffusers' stochastic DDPM on its default "leading" grid (t = 90, 80, ..., 0 for K = 10:
    Chi et al.'s and LeRobot's sampler at K steps). Its first step is not at t = T - 1, so
    it wants K of 10 or more: at K = 1 it runs the single step t = 0 on pure noise.
``ddpm_trailing``
    the same stochastic DDPM steps on the trailing grid of ``ddim``, K = 1 included.
``ddim_leading``
    deterministic DDIM on ``ddpm``'s leading grid (the same caveat at small K): with
    ``ddpm_trailing`` it tells the grid's share of a difference from the noise's.
``ddim_grid``
    deterministic DDIM on dpkit's own trailing grid ``round(T (K - k) / K) - 1``: the
    grid that progressive distillation halves, so every student step spans exactly two
    teacher steps (:meth:`DiffusionModel.grid`).
``consistency``
    a consistency function (Song et al. 2023) ``f(z_t, t) -> x0`` applied once, and
    for K > 1 re-noised to the next time of the trailing K-grid and applied again
    (multistep consistency sampling). Uses ``cfg.diffusion.sigma_data``.

A policy names its sampler and default step count in its config
(``policy_config.diffusion.sampler`` / ``.inference_steps``); distillation writes the
student's there. New engines (a compiled or exported graph) register themselves
with :func:`register` under a name of their own.
"""

from __future__ import annotations

from typing import Callable

import torch

from dpkit.config import DpkitError
from dpkit.policy import guidance

_REGISTRY: dict[str, "Sampler"] = {}


class Sampler:
    """Base class: ``sample`` maps (model, cond, steps, generators) to a chunk."""

    name: str = ""

    def sample(self, model, cond: torch.Tensor, steps: int,
               generators: list[torch.Generator] | None = None, guide=None) -> torch.Tensor:
        """``guide``: a :class:`dpkit.policy.guidance.Guide` (real-time chunking) or None."""
        raise NotImplementedError

    def nfe(self, steps: int) -> int:
        """Network evaluations per chunk at ``steps`` (every sampler here: one per step)."""
        return int(steps)


def register(sampler: Sampler) -> Sampler:
    """Make ``sampler`` reachable by its name (a later registration replaces an earlier one)."""
    if not sampler.name:
        raise ValueError("a sampler needs a name")
    _REGISTRY[sampler.name] = sampler
    return sampler


def get_sampler(name: str) -> Sampler:
    try:
        return _REGISTRY[name]
    except KeyError:
        raise DpkitError(f"unknown sampler '{name}' (known: {', '.join(sampler_names())})") from None


def sampler_names() -> tuple[str, ...]:
    return tuple(_REGISTRY)


# ---------------------------------------------------------------- diffusers' schedulers
class DiffusersSampler(Sampler):
    """One of diffusers' schedulers, built from the model's diffusion config and cached
    on the model (a scheduler holds per-call state, so one model's calls run in turn)."""

    def __init__(self, name: str):
        self.name = name

    def sample(self, model, cond, steps, generators=None, guide=None):
        sched = model.scheduler(self.name)
        sched.set_timesteps(int(steps))
        x = model.initial_noise(cond.shape[0], generators)
        extra = {"generator": generators} if self.name.startswith("ddpm") and generators is not None else {}
        for t in sched.timesteps:
            x = guidance.apply(guide, model, x, t)
            out = model.unet(x, t.to(x.device).expand(x.shape[0]), cond)
            x = sched.step(out, t, x, **extra).prev_sample
        return guidance.finish(guide, x)


# ---------------------------------------------------------------- dpkit's DDIM grid
class GridSampler(Sampler):
    """Deterministic DDIM on :meth:`DiffusionModel.grid` (diffusers' arithmetic, eta = 0)."""

    name = "ddim_grid"

    def sample(self, model, cond, steps, generators=None, guide=None, x: torch.Tensor | None = None,
               unet: Callable | None = None):
        unet = unet or model.unet
        grid = model.grid(int(steps))
        x = model.initial_noise(cond.shape[0], generators) if x is None else x
        for k, t in enumerate(grid):
            t_prev = grid[k + 1] if k + 1 < len(grid) else -1
            x = guidance.apply(guide, model, x, t)
            out = unet(x, torch.full((x.shape[0],), t, dtype=torch.long, device=x.device), cond)
            x = model.ddim_step(out, t, t_prev, x)
        return guidance.finish(guide, x)


# ---------------------------------------------------------------- consistency models
def consistency_fn(model, z: torch.Tensor, t: torch.Tensor, cond: torch.Tensor,
                   sigma_data: float, unet: Callable | None = None) -> torch.Tensor:
    """f(z, t) = c_skip(s) z / alpha_t + c_out(s) F(z, t), s = sigma_t / alpha_t (EDM/CM
    coefficients with the VE noise level of the VP sample; F is the U-Net):

        c_skip = sd^2 / ((s - s_0)^2 + sd^2),   c_out = sd (s - s_0) / sqrt(sd^2 + s^2)

    so that f(z, t_0) = z at the clean end, whatever F."""
    unet = unet or model.unet
    a = model._bcast(model.alpha_bar(t), z)
    alpha, sigma = a.sqrt(), (1 - a).sqrt()
    s = sigma / alpha
    a0 = model.alpha_bar(0)
    s0 = ((1 - a0) / a0).sqrt()
    sd2 = sigma_data ** 2
    # c_skip / alpha written without the huge 1/alpha at high noise.
    k_skip = sd2 * alpha / (((sigma - s0 * alpha) ** 2) + sd2 * alpha ** 2)
    c_out = sigma_data * (s - s0) / (sd2 + s ** 2).sqrt()
    return k_skip * z + c_out * unet(z, t, cond)


class ConsistencySampler(Sampler):
    """x0 = f(z_T, T); with K steps, re-noise x0 to the next time of the trailing K-grid
    (fresh noise from the same per-row generators) and apply f again."""

    name = "consistency"

    def sample(self, model, cond, steps, generators=None, guide=None):
        sd = float(model.cfg.diffusion.sigma_data)
        x = model.initial_noise(cond.shape[0], generators)
        x0 = None
        for k, t in enumerate(model.grid(int(steps))):
            tt = torch.full((x.shape[0],), t, dtype=torch.long, device=x.device)
            if k > 0:
                a = model.alpha_bar(t)
                noise = model.initial_noise(cond.shape[0], generators)
                x = a.sqrt() * x0 + (1 - a).sqrt() * noise
            x = guidance.apply(guide, model, x, t)
            x0 = consistency_fn(model, x, tt, cond, sd).clamp(-1.0, 1.0)
        return guidance.finish(guide, x0)


for _name in ("ddpm", "ddpm_trailing", "ddim", "ddim_leading", "dpmsolver"):
    register(DiffusersSampler(_name))
register(GridSampler())
register(ConsistencySampler())
