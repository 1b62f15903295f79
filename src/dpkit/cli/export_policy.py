"""dpkit export-policy CKPT --steps K --out DIR [--format onnx] [--sampler NAME] [--check true]

Writes the policy's whole chunk at K denoising steps as one ONNX graph (``DIR/policy.onnx``
beside its ``policy.json``); ``dpkit eval DIR`` runs it with ONNX Runtime on the same seeded
episodes as the checkpoint (docs/engines.md). Needs ``pip install "dpkit[onnx]"``."""

from __future__ import annotations

from dataclasses import dataclass

from dpkit.config import DpkitError

USAGE = "CKPT --steps K --out DIR [--format onnx] [--sampler ddim|ddim_grid|consistency] [--check true]"
POSITIONAL = "checkpoint"


@dataclass
class Config:
    """Export a diffusion policy's chunk at a fixed number of steps as one graph."""

    checkpoint: str = ""
    out: str = ""
    steps: int = 0                  # denoising steps folded into the graph (0: the policy's default)
    format: str = "onnx"
    sampler: str = ""               # replaces the checkpoint's sampler; empty: its own
    check: bool = True              # compare with the eager policy on the same seeded noise

    def validate(self) -> None:
        if not self.checkpoint:
            raise DpkitError("export-policy needs a checkpoint")
        if not self.out:
            raise DpkitError("export-policy needs --out DIR")
        if self.format != "onnx":
            raise DpkitError(f"unknown export format '{self.format}' (known: onnx)")
        if self.steps < 0:
            raise DpkitError("--steps must be positive (0: the policy's default)")


def run(cfg: Config) -> int:
    from dpkit.engines.onnx import export_onnx
    facts = export_onnx(cfg.checkpoint, cfg.steps, cfg.out, sampler=cfg.sampler, check=cfg.check)
    line = f"exported {cfg.checkpoint} at K = {facts['steps']} ({facts['sampler']}) to {cfg.out} " \
           f"in {facts['export_seconds']:.1f} s"
    if "parity" in facts:
        line += f"; max |action - eager| = {facts['parity']['max_abs_diff']:.2e}"
    print(line)
    print(f"evaluate it with: dpkit eval {cfg.out}")
    return 0
