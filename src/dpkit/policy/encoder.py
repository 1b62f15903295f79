"""Image encoder: ResNet-18 topology with GroupNorm and spatial softmax (Chi et al. 2023).

Written here because torchvision does not import beside the CPU torch build these
machines use. BatchNorm is replaced by GroupNorm (batch statistics interact badly
with EMA weights, Chi et al. §4), global average pooling by a spatial softmax that
turns each of K feature maps into the expected (x, y) of its activation.
"""

from __future__ import annotations

import torch
import torch.nn as nn
import torch.nn.functional as F

from dpkit.policy.config import EncoderConfig


def _gn(channels: int, group_size: int) -> nn.GroupNorm:
    return nn.GroupNorm(max(1, channels // group_size), channels)


class BasicBlock(nn.Module):
    def __init__(self, cin: int, cout: int, stride: int, group_size: int):
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.norm1 = _gn(cout, group_size)
        self.conv2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.norm2 = _gn(cout, group_size)
        self.skip = None
        if stride != 1 or cin != cout:
            self.skip = nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), _gn(cout, group_size))

    def forward(self, x):
        y = F.relu(self.norm1(self.conv1(x)))
        y = self.norm2(self.conv2(y))
        return F.relu(y + (x if self.skip is None else self.skip(x)))


class SpatialSoftmax(nn.Module):
    """K keypoints: softmax over each of K 1x1-conv maps, expected (x, y) in [-1, 1]."""

    def __init__(self, channels: int, keypoints: int):
        super().__init__()
        self.proj = nn.Conv2d(channels, keypoints, 1)
        self.keypoints = keypoints

    def forward(self, x):
        b = x.shape[0]
        h, w = int(x.shape[-2]), int(x.shape[-1])              # constants in an exported graph (a 1-wide
        logits = self.proj(x).flatten(2)                        # linspace would divide by 0 there); (B, K, H*W)
        attn = logits.softmax(-1)
        ys = torch.linspace(-1, 1, h, device=x.device, dtype=x.dtype)
        xs = torch.linspace(-1, 1, w, device=x.device, dtype=x.dtype)
        gy, gx = torch.meshgrid(ys, xs, indexing="ij")
        grid = torch.stack([gx.reshape(-1), gy.reshape(-1)], -1)  # (H*W, 2)
        return (attn @ grid).reshape(b, self.keypoints * 2)


class ResNetGN(nn.Module):
    """ResNet-18-style trunk (4 stages of BasicBlocks) + spatial-softmax head."""

    def __init__(self, cfg: EncoderConfig, in_channels: int = 3):
        super().__init__()
        w = cfg.widths
        stem = [nn.Conv2d(in_channels, w[0], 7, 2, 3, bias=False), _gn(w[0], cfg.group_size), nn.ReLU()]
        if cfg.stem_pool:
            stem.append(nn.MaxPool2d(3, 2, 1))
        self.stem = nn.Sequential(*stem)
        stages, cin = [], w[0]
        for i, (cout, n) in enumerate(zip(w, cfg.blocks)):
            blocks = [BasicBlock(cin, cout, 1 if i == 0 else 2, cfg.group_size)]
            blocks += [BasicBlock(cout, cout, 1, cfg.group_size) for _ in range(n - 1)]
            stages.append(nn.Sequential(*blocks))
            cin = cout
        self.stages = nn.Sequential(*stages)
        self.pool = SpatialSoftmax(cin, cfg.keypoints)
        self.out = nn.Linear(cfg.keypoints * 2, cfg.feature_dim)
        self.feature_dim = cfg.feature_dim

    def forward(self, x):
        return self.out(self.pool(self.stages(self.stem(x))))


def crop_images(x: torch.Tensor, size: int, train: bool, generator: torch.Generator | None = None) -> torch.Tensor:
    """Random crop (training) or centre crop (evaluation) of (N, C, H, W) images."""
    n, _, h, w = x.shape
    if size >= h and size >= w:
        return x
    if not train:
        top, left = (h - size) // 2, (w - size) // 2
        return x[:, :, top:top + size, left:left + size]
    tops = torch.randint(0, h - size + 1, (n,), generator=generator).to(x.device)   # drawn on the CPU
    lefts = torch.randint(0, w - size + 1, (n,), generator=generator).to(x.device)
    rows = (tops[:, None] + torch.arange(size, device=x.device))  # (N, size)
    cols = (lefts[:, None] + torch.arange(size, device=x.device))
    idx_n = torch.arange(n, device=x.device)[:, None, None]
    # Gather per-sample windows: (N, C, size, size).
    out = x.permute(0, 2, 3, 1)[idx_n, rows[:, :, None], cols[:, None, :]]
    return out.permute(0, 3, 1, 2).contiguous()


class ObsEncoder(nn.Module):
    """Encodes a dict of (B, To, ...) observations into a (B, To * D) condition.

    Images (uint8 HWC or float CHW in [-1, 1]) go through one ResNet per camera (or one
    shared), low-dimensional inputs are concatenated as they are (already normalised).
    """

    def __init__(self, cfg: EncoderConfig, image_keys: tuple[str, ...], lowdim_dim: int):
        super().__init__()
        self.cfg = cfg
        self.image_keys = tuple(image_keys)
        if self.image_keys:
            if cfg.shared:
                shared = ResNetGN(cfg)
                self.nets = nn.ModuleDict({k: shared for k in self.image_keys})
            else:
                self.nets = nn.ModuleDict({k: ResNetGN(cfg) for k in self.image_keys})
        else:
            self.nets = nn.ModuleDict()
        self.lowdim_dim = lowdim_dim
        self.step_dim = lowdim_dim + len(self.image_keys) * cfg.feature_dim

    def forward(self, images: dict[str, torch.Tensor], lowdim: torch.Tensor, train: bool = False,
                generator: torch.Generator | None = None) -> torch.Tensor:
        b, to = lowdim.shape[:2]
        feats = [lowdim]
        for key in self.image_keys:
            x = images[key]                                       # (B, To, C, H, W) float in [-1, 1]
            x = x.reshape(b * to, *x.shape[2:])
            x = crop_images(x, self.cfg.crop, train, generator)
            feats.append(self.nets[key](x).reshape(b, to, -1))
        return torch.cat(feats, dim=-1).reshape(b, -1)
