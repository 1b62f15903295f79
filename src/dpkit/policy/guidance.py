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
actions and continues it. The finished chunk is left as the network made it: its
committed positions are never executed (the queued actions are), and what the network
planned there is what the seam correction of relative actions needs
(:mod:`dpkit.policy.base`, ``reanchor``). ``finish`` can instead set the committed
positions to their targets (``"committed"``, dpkit up to stop 38: hid that plan; Table
5.5's K = 10 teacher 32.8 % then, 46.6 % now) or blend every position by its weight
(``"all"``: made the teacher follow its stale plan, 30 -> 14 %): docs/realtime.md. It costs no network
evaluation and works with every sampler (the sampler calls :meth:`Guide.apply` before
each evaluation and :meth:`Guide.finish` at the end).

A **1-step student** evaluates the network once, from pure noise (abar_T ~ 0), so
the replacement changes (next to) nothing it sees: for it RTC is asynchronous execution.
Steering it would need gradient guidance through the network (backward passes: not done
here). A 2-step student sees the pulled sample at its second evaluation.
"""

from __future__ import annotations

import torch


class Guide:
    """Targets (B, T, A) in normalised action units and weights (B, T) in [0, 1]."""

    FINISHES = ("none", "committed", "all")

    def __init__(self, targets: torch.Tensor, weights: torch.Tensor, finish: str = "none"):
        if finish not in self.FINISHES:
            raise ValueError(f"unknown finish '{finish}' (known: {', '.join(self.FINISHES)})")
        w = weights.to(torch.float32).clamp(0.0, 1.0)
        self.weights = w.unsqueeze(-1)
        self.targets = torch.nan_to_num(targets.to(torch.float32))
        self.noise: torch.Tensor | None = None
        self.finish_mode = finish

    def apply(self, model, x: torch.Tensor, t) -> torch.Tensor:
        """The sample at timestep ``t`` (int or 0-d tensor) pulled toward the noised targets."""
        if self.noise is None:
            self.noise = x.detach().clone()        # the call's initial noise z
        if self.targets.device != x.device:
            self.targets, self.weights = self.targets.to(x.device), self.weights.to(x.device)
        a = model.alpha_bar(int(t)).to(x.dtype)
        known = a.sqrt() * self.targets + (1 - a).sqrt() * self.noise
        return x + self.weights * (known - x)

    def finish(self, x0: torch.Tensor) -> torch.Tensor:
        """The finished chunk: as the network made it (``none``), its committed positions
        (weight 1) set to their targets (``committed``), or every position blended by its
        weight (``all``)."""
        if self.finish_mode == "none":
            return x0
        w = self.weights if self.finish_mode == "all" else (self.weights >= 1.0).to(x0.dtype)
        return x0 + w * (self.targets - x0)


def apply(guide: Guide | None, model, x: torch.Tensor, t) -> torch.Tensor:
    return x if guide is None else guide.apply(model, x, t)


def finish(guide: Guide | None, x0: torch.Tensor) -> torch.Tensor:
    return x0 if guide is None else guide.finish(x0)
