"""Training-free guidance of a chunk toward known actions: real-time chunking (RTC).

When the next chunk is computed while the current one still runs (``execution: rtc``,
:mod:`dpkit.policy.base`), the actions the robot will execute during the call are
already fixed, and the rest of the old chunk is a plan the new one should not jump
away from. Black et al. (2025, "Real-Time Execution of Action Chunking Flow
Policies") steer a flow policy's sampling toward them with per-position weights: 1
on the committed actions, decaying over the rest of the overlap, 0 beyond it.

dpkit does this for diffusion policies by *replacement inpainting* (as Janner et al.
2022 condition a diffusion planner on its current state): before every network call
at timestep t, the known positions of the sample are pulled toward the targets noised
to the same level with the call's own initial noise z,

    x_t <- x_t + w * (sqrt(abar_t) * target + sqrt(1 - abar_t) * z - x_t),

so the network denoises a sample whose prefix already agrees with the committed
actions and continues it; in the finished chunk only the committed positions (w = 1)
are set to their targets, the soft ones stay as the network made them (blending them
as well, ``soft_finish``, made the teacher follow its stale plan: docs/realtime.md).
It costs no network evaluation and works with every sampler (the sampler calls
:meth:`Guide.apply` before each evaluation and :meth:`Guide.finish` at the end).

A **1-step student** evaluates the network once, from pure noise (abar_T ~ 0), so
the replacement changes nothing it sees, and its committed positions are replaced by
the queued actions anyway: for it RTC is asynchronous execution, exactly. Steering it
would need gradient guidance through the network (backward passes: not done here). A
2-step student sees the pulled sample at its second evaluation.
"""

from __future__ import annotations

import torch


class Guide:
    """Targets (B, T, A) in normalised action units and weights (B, T) in [0, 1]."""

    def __init__(self, targets: torch.Tensor, weights: torch.Tensor, soft_finish: bool = False):
        w = weights.to(torch.float32).clamp(0.0, 1.0)
        self.weights = w.unsqueeze(-1)
        self.targets = torch.nan_to_num(targets.to(torch.float32))
        self.noise: torch.Tensor | None = None
        self.soft_finish = soft_finish

    def apply(self, model, x: torch.Tensor, t) -> torch.Tensor:
        """The sample at timestep ``t`` (int or 0-d tensor) pulled toward the noised targets."""
        if self.noise is None:
            self.noise = x.detach().clone()        # the call's initial noise z
        a = model.alpha_bar(int(t)).to(x.dtype)
        known = a.sqrt() * self.targets + (1 - a).sqrt() * self.noise
        return x + self.weights * (known - x)

    def finish(self, x0: torch.Tensor) -> torch.Tensor:
        """The finished chunk: committed positions (weight 1) set to their targets; the soft
        ones are left to the network (``soft_finish``: blended as well)."""
        w = self.weights if self.soft_finish else (self.weights >= 1.0).to(x0.dtype)
        return x0 + w * (self.targets - x0)


def apply(guide: Guide | None, model, x: torch.Tensor, t) -> torch.Tensor:
    return x if guide is None else guide.apply(model, x, t)


def finish(guide: Guide | None, x0: torch.Tensor) -> torch.Tensor:
    return x0 if guide is None else guide.finish(x0)
