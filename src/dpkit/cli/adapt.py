"""dpkit adapt POLICY --out DIR [--adaptive.source coverage|confidence] [--adaptive.base_steps 1 --adaptive.max_steps 4]"""

from __future__ import annotations

from dpkit.adapt.run import AdaptConfig, make_adaptive

Config = AdaptConfig
POSITIONAL = "policy"
USAGE = "POLICY --out DIR [--adaptive.source coverage|confidence] [--adaptive.base_steps K] " \
        "[--adaptive.max_steps K] [--adaptive.min_speed S] [--overwrite]"


def run(cfg: AdaptConfig) -> int:
    r = make_adaptive(cfg)
    fit = f" (criticality fitted in {r['fit_seconds']:.1f} s)" if r["fit_seconds"] is not None else ""
    print(f"adaptive policy in {r['out']}{fit}")
    return 0
