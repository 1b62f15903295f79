"""dpkit filter DATA --drop-worst 10% --by smoothness --out NEW.zarr
dpkit filter DATA --drop-start-box 0.28,0.40,0.10,0.35 --out THINNED.zarr

Scores every episode of DATA (see dpkit score), drops the worst ones by one
score and writes the rest to a new store; DATA is never changed. ``--drop-worst``
takes a percentage (``10%``), a fraction below 1 (``0.1``) or a whole number of
episodes (``10``); shares are rounded to the nearest episode. The new store keeps
the source's attributes, adds a ``filtered`` note (source, score, dropped episode
indices, config) and a per-episode ``source_episode`` index, and gets
``filter_config.yaml`` beside its data. ``--drop-start-box x_min,x_max,y_min,y_max``
(metres) also drops every episode whose cube starts inside that box: a store with a
gap in its start region (issue 7's thinned store); the two options combine.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from dpkit.config import DpkitError, save_config
from dpkit.data.filtering import filter_store
from dpkit.data.quality import SCORES, QualityConfig, score_store

USAGE = ("DATA.zarr [--drop-worst 10%|0.1|N --by smoothness|coverage|diversity|error_handling] "
         "[--drop-start-box X0,X1,Y0,Y1] --out NEW.zarr")
POSITIONAL = "data"


@dataclass
class Config(QualityConfig):
    """Write a new store without the worst episodes by one data-quality score."""

    data: str = ""
    out: str = ""
    drop_worst: str = ""
    by: str = "smoothness"
    drop_start_box: tuple[float, float, float, float] | None = None

    def validate(self) -> None:
        super().validate()
        if not self.data:
            raise DpkitError("filter needs a source store: dpkit filter DATA.zarr --drop-worst 10% --out NEW.zarr")
        if not self.out:
            raise DpkitError("filter needs --out NEW.zarr")
        if not self.drop_worst and self.drop_start_box is None:
            raise DpkitError("filter needs --drop-worst (e.g. 10%, 0.1 or 10) or --drop-start-box X0,X1,Y0,Y1")
        if self.by not in SCORES:
            raise DpkitError(f"--by '{self.by}' is not one of {', '.join(SCORES)}")


def run(cfg: Config) -> int:
    summary = filter_store(cfg.data, cfg.out, cfg.by, cfg.drop_worst, cfg, start_box=cfg.drop_start_box)
    save_config(cfg, os.path.join(cfg.out, "filter_config.yaml"))
    after = score_store(cfg.out, cfg).dataset
    before = summary["scores_before"]
    why = []
    if cfg.drop_worst:
        why.append(f"by {cfg.by}")
    if cfg.drop_start_box is not None:
        why.append(f"{len(summary['dropped_in_start_box'])} starting in box "
                   + ",".join(f"{v:g}" for v in cfg.drop_start_box))
    print(f"dropped {len(summary['dropped'])} of {summary['episodes_before']} episodes ({'; '.join(why)}) "
          f"(kept {summary['kept']}, lowest kept {cfg.by} {summary['threshold']:.1f}); wrote {cfg.out}")
    print("  before: " + ", ".join(f"{k} {before[k]:.1f}" for k in SCORES))
    print("  after:  " + ", ".join(f"{k} {after[k]:.1f}" for k in SCORES))
    return 0
