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
gap in its start region (the thinned store of docs/adaptive.md); the two options combine.
"""

from __future__ import annotations

from dpkit.data.quality import SCORES, FilterConfig, filter_command

USAGE = ("DATA.zarr [--drop-worst 10%|0.1|N --by smoothness|coverage|diversity|error_handling] "
         "[--drop-start-box X0,X1,Y0,Y1] --out NEW.zarr")
POSITIONAL = "data"
Config = FilterConfig


def run(cfg: FilterConfig) -> int:
    summary = filter_command(cfg)
    before, after = summary["scores_before"], summary["scores_after"]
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
