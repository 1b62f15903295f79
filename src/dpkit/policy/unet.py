"""Conditional 1-D temporal U-Net (Chi et al. 2023, after Janner et al. 2022).

Residual blocks of two (Conv1d, GroupNorm, Mish), FiLM-conditioned on the diffusion
step embedding and the observation features in every block; strided-conv down,
transposed-conv up, skip connections, final Conv1d (optionally tanh-bounded for
sample prediction).
"""

from __future__ import annotations

import math

import torch
import torch.nn as nn

from dpkit.policy.config import UNetConfig


class SinusoidalEmbedding(nn.Module):
    def __init__(self, dim: int):
        super().__init__()
        self.dim = dim

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        half = self.dim // 2
        freqs = torch.exp(-math.log(10000.0) * torch.arange(half, device=t.device, dtype=torch.float32) / (half - 1))
        args = t.float()[:, None] * freqs[None]
        return torch.cat([args.sin(), args.cos()], dim=-1)


class ConvBlock(nn.Sequential):
    def __init__(self, cin: int, cout: int, k: int, groups: int):
        super().__init__(nn.Conv1d(cin, cout, k, padding=k // 2), nn.GroupNorm(groups, cout), nn.Mish())


class ResBlock(nn.Module):
    """Two conv blocks; FiLM (per-channel scale and bias) from the condition between them."""

    def __init__(self, cin: int, cout: int, cond_dim: int, k: int, groups: int):
        super().__init__()
        self.block1 = ConvBlock(cin, cout, k, groups)
        self.block2 = ConvBlock(cout, cout, k, groups)
        self.film = nn.Sequential(nn.Mish(), nn.Linear(cond_dim, 2 * cout))
        self.skip = nn.Conv1d(cin, cout, 1) if cin != cout else nn.Identity()
        self.cout = cout

    def forward(self, x, cond):
        y = self.block1(x)
        scale, bias = self.film(cond).unsqueeze(-1).chunk(2, dim=1)
        y = self.block2(scale * y + bias)
        return y + self.skip(x)


class ConditionalUnet1D(nn.Module):
    def __init__(self, action_dim: int, cond_dim: int, cfg: UNetConfig):
        super().__init__()
        e = cfg.step_embed_dim
        self.step_embed = nn.Sequential(SinusoidalEmbedding(e), nn.Linear(e, 4 * e), nn.Mish(), nn.Linear(4 * e, e))
        c = e + cond_dim
        dims = [action_dim, *cfg.down_dims]
        k, g = cfg.kernel_size, cfg.n_groups
        self.down = nn.ModuleList()
        for i, (cin, cout) in enumerate(zip(dims[:-1], dims[1:])):
            last = i == len(dims) - 2
            self.down.append(nn.ModuleList([
                ResBlock(cin, cout, c, k, g), ResBlock(cout, cout, c, k, g),
                nn.Conv1d(cout, cout, 3, 2, 1) if not last else nn.Identity()]))
        mid = dims[-1]
        self.mid = nn.ModuleList([ResBlock(mid, mid, c, k, g), ResBlock(mid, mid, c, k, g)])
        self.up = nn.ModuleList()
        rev = list(reversed(cfg.down_dims))
        for i, (cout, cin) in enumerate(zip(rev[1:], rev[:-1])):
            self.up.append(nn.ModuleList([
                ResBlock(cin * 2, cout, c, k, g), ResBlock(cout, cout, c, k, g),
                nn.ConvTranspose1d(cout, cout, 4, 2, 1)]))
        self.final = nn.Sequential(ConvBlock(cfg.down_dims[0], cfg.down_dims[0], k, g),
                                   nn.Conv1d(cfg.down_dims[0], action_dim, 1))
        self.final_tanh = cfg.final_tanh

    def forward(self, sample: torch.Tensor, timestep: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        """sample (B, T, A), timestep (B,) or scalar, cond (B, C) -> (B, T, A)."""
        x = sample.transpose(1, 2)
        if not torch.is_tensor(timestep) or timestep.dim() == 0:
            timestep = torch.full((x.shape[0],), float(timestep), device=x.device)
        c = torch.cat([self.step_embed(timestep), cond], dim=-1)
        skips = []
        for res1, res2, down in self.down:
            x = res2(res1(x, c), c)
            skips.append(x)
            x = down(x)
        for res in self.mid:
            x = res(x, c)
        for res1, res2, up in self.up:
            x = torch.cat([x, skips.pop()], dim=1)
            x = up(res2(res1(x, c), c))
        x = self.final(x)
        if self.final_tanh:
            x = torch.tanh(x)
        return x.transpose(1, 2)
