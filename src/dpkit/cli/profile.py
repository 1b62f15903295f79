"""dpkit profile CKPT [--steps 1,2,4,10] [--runs 20] [--threads 1] [--name NAME] [--out FILE]"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from dpkit.config import DpkitError

POSITIONAL = "checkpoint"
USAGE = "CKPT [--steps 1,2,4,10] [--runs 20] [--threads 1] [--name NAME] [--out latency_profile.json]"


@dataclass
class Config:
    """Measure this machine's latency profile (a + b * NFE per call) for a checkpoint."""

    checkpoint: str = ""
    steps: tuple[int, ...] = (1, 2, 4, 10)
    runs: int = 20
    threads: int = 1                 # torch threads (evaluation workers use 1)
    name: str = "cpu-here"
    out: str = "latency_profile.json"

    def validate(self) -> None:
        if not self.checkpoint:
            raise DpkitError("profile needs a checkpoint")


def run(cfg: Config) -> int:
    from dpkit.eval.profiling import measure_profile
    prof = measure_profile(cfg.checkpoint, list(cfg.steps), cfg.runs, cfg.threads, cfg.name,
                           log=lambda line: print(line, flush=True))
    print(f"profile {cfg.name}: a = {1000 * prof['a_s']:.2f} ms, b = {1000 * prof['b_s']:.2f} ms per NFE")
    out = Path(cfg.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(prof, indent=1))
    print(f"wrote {out} (use: dpkit eval CKPT --latency profile --latency_profile {out})")
    return 0
