"""dpkit quickstart [--out DIR]"""

from __future__ import annotations

from dpkit.quickstart import QuickstartConfig, quickstart

Config = QuickstartConfig
USAGE = "[--out DIR] [--demos N] [--expert grid|smooth|fast] [--train_steps N] [--episodes N] [--videos N] [--device auto|cpu|cuda[:N]|mps]"


def run(cfg: QuickstartConfig) -> int:
    quickstart(cfg)
    return 0
