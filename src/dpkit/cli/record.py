"""dpkit record --expert smooth|grid|fast|teleop-sliders|teleop-mouse --episodes N --obs state,rgb,seg --seed S --out DATA.zarr"""

from __future__ import annotations

import json

from dpkit.record.recorder import RecordConfig, record, record_config

Config = RecordConfig
USAGE = "--out DATA.zarr [--expert smooth|grid|fast|teleop-sliders|teleop-mouse] [--episodes N] " \
        "[--obs state,rgb,seg,wrist] [--seed S] [--variant push|time-critical] [--workers W] " \
        "[--vary SET|KEY=VALUE[,...]]"


build = record_config     # --variant time-critical: the variant's expert and env defaults below the given values


def run(cfg: RecordConfig) -> int:
    summary = record(cfg)
    if summary.get("teleop"):
        print(json.dumps(summary))
        return 0
    lo, hi = summary["ci95"]
    print(f"expert '{cfg.expert}': {summary['successes']}/{summary['attempts']} successful "
          f"({100 * summary['success_rate']:.1f} %, 95 % CI {100 * lo:.1f}-{100 * hi:.1f} %) "
          f"in {summary['seconds']:.1f} s")
    strat = ", ".join(f"{k} {v}" for k, v in summary["strategies"].items() if v)
    print(f"push strategies: {strat}")
    if cfg.env.vary:
        print(f"variations per episode: {','.join(cfg.env.vary)}")
    print(f"store {summary['store']}: {summary['episodes_in_store']} episodes, {summary['steps_in_store']} steps")
    return 0
