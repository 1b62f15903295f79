"""The diffusion model: observation encoder + conditional U-Net + noise schedules.

Training uses diffusers' DDPM schedule; sampling goes through the samplers of
:mod:`dpkit.policy.samplers`, chosen by name. Few-step samplers use "trailing"
timestep spacing, so K = 1 starts from the last training step (pure noise) rather
than from t = 0.
"""

from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F
from diffusers import DDIMScheduler, DDPMScheduler, DPMSolverMultistepScheduler

from dpkit.policy.config import DiffusionConfig, PolicyConfig
from dpkit.policy.encoder import ObsEncoder
from dpkit.policy.samplers import get_sampler
from dpkit.policy.unet import ConditionalUnet1D


# The grid of timesteps of DDPM and DDIM: "leading" (diffusers' default for DDPM, Chi et al.'s and
# LeRobot's: 90, 80, ..., 0 at K = 10) or "trailing" (99, 89, ..., 9: K = 1 starts from pure noise)
_GRIDS = {"ddpm": "leading", "ddpm_trailing": "trailing", "ddim": "trailing", "ddim_leading": "leading"}


def make_scheduler(cfg: DiffusionConfig, sampler: str = "ddpm", prediction_type: str | None = None):
    common = dict(num_train_timesteps=cfg.num_train_timesteps, beta_schedule=cfg.beta_schedule,
                  prediction_type=prediction_type or cfg.prediction_type)
    if sampler in _GRIDS and sampler.startswith("ddpm"):
        return DDPMScheduler(clip_sample=cfg.clip_sample, variance_type="fixed_small",
                             timestep_spacing=_GRIDS[sampler], **common)
    if sampler in _GRIDS:
        return DDIMScheduler(clip_sample=cfg.clip_sample, set_alpha_to_one=True, steps_offset=0,
                             timestep_spacing=_GRIDS[sampler], **common)
    if sampler == "dpmsolver":
        return DPMSolverMultistepScheduler(algorithm_type="dpmsolver++", solver_order=2,
                                           timestep_spacing="trailing", final_sigmas_type="zero", **common)
    raise ValueError(f"unknown sampler {sampler}")


class DiffusionModel(nn.Module):
    def __init__(self, cfg: PolicyConfig, lowdim_dim: int, action_dim: int):
        super().__init__()
        self.cfg = cfg
        self.action_dim = action_dim
        self.encoder = ObsEncoder(cfg.encoder, cfg.image_keys, lowdim_dim)
        cond_dim = self.encoder.step_dim * cfg.n_obs_steps
        self.unet = ConditionalUnet1D(action_dim, cond_dim, cfg.unet)
        self.train_scheduler = make_scheduler(cfg.diffusion, "ddpm")
        ac = self.train_scheduler.alphas_cumprod.to(torch.float32)
        self.register_buffer("alphas_cumprod", ac, persistent=False)
        self._schedulers: dict[str, object] = {}

    # ------------------------------------------------------------ parametrisation
    def coefficients(self, t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """alpha_t, sigma_t for integer timesteps (B,), shaped (B, 1, 1)."""
        a = self.alphas_cumprod[t.long()].view(-1, 1, 1)
        return a.sqrt(), (1 - a).sqrt()

    def to_x0(self, output: torch.Tensor, xt: torch.Tensor, t: torch.Tensor,
              prediction_type: str | None = None) -> torch.Tensor:
        """Network output in its parametrisation -> predicted clean sample x0."""
        pt = prediction_type or self.cfg.diffusion.prediction_type
        alpha, sigma = self.coefficients(t)
        if pt == "sample":
            return output
        if pt == "epsilon":
            return (xt - sigma * output) / alpha.clamp_min(1e-4)
        return alpha * xt - sigma * output        # v = alpha * eps - sigma * x0

    def to_eps(self, output: torch.Tensor, xt: torch.Tensor, t: torch.Tensor,
               prediction_type: str | None = None) -> torch.Tensor:
        pt = prediction_type or self.cfg.diffusion.prediction_type
        alpha, sigma = self.coefficients(t)
        if pt == "epsilon":
            return output
        if pt == "sample":
            return (xt - alpha * output) / sigma.clamp_min(1e-4)
        return sigma * xt + alpha * output

    # ------------------------------------------------------------ training
    def encode(self, images: dict[str, torch.Tensor], lowdim: torch.Tensor, train: bool = False,
               generator: torch.Generator | None = None) -> torch.Tensor:
        return self.encoder(images, lowdim, train=train, generator=generator)

    def loss(self, images, lowdim, actions, generator: torch.Generator | None = None) -> torch.Tensor:
        """The denoising loss of one batch (actions normalised, (B, T, A))."""
        cond = self.encode(images, lowdim, train=True, generator=generator)
        b = actions.shape[0]
        # Drawn on the CPU from the step's seeded generator (the same numbers on every device).
        noise = torch.randn(actions.shape, generator=generator).to(actions.device)
        t = torch.randint(0, self.cfg.diffusion.num_train_timesteps, (b,), generator=generator).to(actions.device)
        xt = self.train_scheduler.add_noise(actions, noise, t)
        pred = self.unet(xt, t, cond)
        pt = self.cfg.diffusion.prediction_type
        if pt == "epsilon":
            target = noise
        elif pt == "sample":
            target = actions
        else:
            target = self.train_scheduler.get_velocity(actions, noise, t)
        return F.mse_loss(pred, target)

    def forward(self, images, lowdim, actions, generator: torch.Generator | None = None) -> torch.Tensor:
        return self.loss(images, lowdim, actions, generator=generator)

    # ------------------------------------------------------------ sampling
    def scheduler(self, name: str):
        """diffusers' scheduler ``name`` for this model's schedule (cached: built once)."""
        if name not in self._schedulers:
            self._schedulers[name] = make_scheduler(self.cfg.diffusion, name)
        return self._schedulers[name]

    def initial_noise(self, batch: int, generators: list[torch.Generator] | None) -> torch.Tensor:
        """Standard normal (B, T, A), drawn on the CPU from the per-row generators (the same
        numbers on every device), then moved to the model's device."""
        shape = (self.cfg.horizon, self.action_dim)
        if generators is None:
            x = torch.randn((batch, *shape))
        else:
            x = torch.stack([torch.randn(shape, generator=g) for g in generators])
        return x.to(self.alphas_cumprod.device)

    # ------------------------------------------------------------ grid DDIM
    def grid(self, steps: int) -> list[int]:
        """Timesteps of a K-step sampler, "trailing": round(T (K-k) / K) - 1, k = 0..K-1.

        For K dividing T this is diffusers' DDIM grid; unlike diffusers (which steps
        back by T // K) the step always lands on the next grid point, so halving K
        (progressive distillation) pairs every student step with two teacher steps.
        """
        T = self.cfg.diffusion.num_train_timesteps
        return [int(round(T * (steps - k) / steps)) - 1 for k in range(steps)]

    def alpha_bar(self, t) -> torch.Tensor:
        """Cumulative alpha at timestep(s) t; t = -1 is the clean end (alpha_bar = 1)."""
        ac = self.alphas_cumprod
        t = torch.as_tensor(t, dtype=torch.long, device=ac.device)
        return torch.where(t >= 0, ac[t.clamp(min=0)], torch.ones((), dtype=ac.dtype, device=ac.device))

    def _bcast(self, a: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        return a.reshape(-1, *([1] * (x.dim() - 1))) if a.dim() else a

    def ddim_step(self, output: torch.Tensor, t, t_prev, x: torch.Tensor,
                  prediction_type: str | None = None) -> torch.Tensor:
        """One deterministic DDIM step t -> t_prev (diffusers' arithmetic, eta = 0).
        ``t`` and ``t_prev`` are ints or per-sample (B,) tensors."""
        pt = prediction_type or self.cfg.diffusion.prediction_type
        a_t = self._bcast(self.alpha_bar(t), x)
        a_prev = self._bcast(self.alpha_bar(t_prev), x)
        b_t = 1 - a_t
        if pt == "epsilon":
            x0 = (x - b_t.sqrt() * output) / a_t.sqrt()
            eps = output
        elif pt == "sample":
            x0 = output
            eps = (x - a_t.sqrt() * x0) / b_t.sqrt()
        else:
            x0 = a_t.sqrt() * x - b_t.sqrt() * output
            eps = a_t.sqrt() * output + b_t.sqrt() * x
        if self.cfg.diffusion.clip_sample:
            x0 = x0.clamp(-1.0, 1.0)
        return a_prev.sqrt() * x0 + (1 - a_prev).sqrt() * eps

    @torch.no_grad()
    def sample(self, cond: torch.Tensor, steps: int, sampler: str = "ddim",
               generators: list[torch.Generator] | None = None) -> torch.Tensor:
        """K-step sampling from noise by a sampler of :mod:`dpkit.policy.samplers`;
        returns normalised actions (B, T, A)."""
        return get_sampler(sampler).sample(self, cond, steps, generators)
