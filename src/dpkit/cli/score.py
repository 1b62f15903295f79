"""dpkit score DATA [DATA ...] --out DIR

Writes ``DIR/scores.json``, ``DIR/scores.png`` and ``DIR/score_config.yaml``.
One store: ``{"store", "dataset": {smoothness, coverage, diversity, error_handling},
"episodes": [...], "details": {...}}``. Several stores:
``{"stores": {name: <the one-store object>}, "order": [names]}``. The definitions
are in :mod:`dpkit.data.quality` and docs/data-quality.md.
"""

from __future__ import annotations

from pathlib import Path

from dpkit.data.quality import SCORES, ScoreConfig, score_stores

USAGE = ("DATA.zarr [DATA.zarr ...] --out DIR [--names a,b] [--regions.belt_width 0.05] "
         "[--smoothness.path ee|ee_target|cube] [--coverage.path cube|ee] [--no-figure] [--overwrite]")
POSITIONAL = "data"
Config = ScoreConfig


def run(cfg: ScoreConfig) -> int:
    _, results, figure = score_stores(cfg)
    width = max(len(r.name) for r in results)
    print(f"{'store':<{width}}  " + "  ".join(f"{k:>14}" for k in SCORES) + "  episodes")
    for r in results:
        print(f"{r.name:<{width}}  " + "  ".join(f"{r.dataset[k]:>14.1f}" for k in SCORES)
              + f"  {r.details['episodes']:>8}")
        for note in r.details["notes"]:
            print(f"  note ({r.name}): {note}")
    seconds = sum(r.seconds for r in results)
    print(f"scored {sum(r.details['episodes'] for r in results)} episodes in {seconds:.2f} s; "
          f"wrote {Path(cfg.out) / 'scores.json'}" + (f" and {figure}" if figure else ""))
    return 0
