"""dpkit score DATA [DATA ...] --out DIR

Writes ``DIR/scores.json``, ``DIR/scores.png`` and ``DIR/score_config.yaml``.
One store: ``{"store", "dataset": {smoothness, coverage, diversity, error_handling},
"episodes": [...], "details": {...}}``. Several stores:
``{"stores": {name: <the one-store object>}, "order": [names]}``. The definitions
are in :mod:`dpkit.data.quality` and docs/data-quality.md.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

from dpkit.config import DpkitError, save_config
from dpkit.data.quality import SCORES, QualityConfig, score_store

USAGE = ("DATA.zarr [DATA.zarr ...] --out DIR [--names a,b] [--regions.belt_width 0.05] "
         "[--smoothness.path ee|ee_target|cube] [--coverage.path cube|ee] [--no-figure]")
POSITIONAL = "data"


@dataclass
class Config(QualityConfig):
    """Data-quality scores (smoothness, coverage, diversity, error handling) of one or more stores."""

    data: list[str] = field(default_factory=list)
    out: str = ""
    names: list[str] = field(default_factory=list)   # labels; default: the store folder names
    no_figure: bool = False

    def validate(self) -> None:
        super().validate()
        if not self.data:
            raise DpkitError("score needs at least one store: dpkit score DATA.zarr --out DIR")
        if not self.out:
            raise DpkitError("score needs --out DIR")
        if self.names and len(self.names) != len(self.data):
            raise DpkitError(f"--names has {len(self.names)} labels for {len(self.data)} stores")


def store_names(paths: list[str], names: list[str]) -> list[str]:
    if names:
        out = list(names)
    else:
        out = [Path(os.path.normpath(p)).stem or "data" for p in paths]
    seen: dict[str, int] = {}
    unique = []
    for n in out:
        seen[n] = seen.get(n, 0) + 1
        unique.append(n if seen[n] == 1 else f"{n}-{seen[n]}")
    return unique


def run(cfg: Config) -> int:
    out = Path(cfg.out)
    if out.exists() and not out.is_dir():
        raise DpkitError(f"--out {out} exists and is not a directory")
    names = store_names(cfg.data, cfg.names)
    t0 = time.perf_counter()
    results = [score_store(path, cfg, name=name) for path, name in zip(cfg.data, names)]
    seconds = time.perf_counter() - t0
    out.mkdir(parents=True, exist_ok=True)
    if len(results) == 1:
        doc = results[0].to_json()
    else:
        doc = {"stores": {r.name: r.to_json() for r in results}, "order": names}
    tmp = out / "scores.json.tmp"
    tmp.write_text(json.dumps(doc, indent=1))
    tmp.replace(out / "scores.json")
    save_config(cfg, out / "score_config.yaml")
    figure = None
    if not cfg.no_figure:
        from dpkit.data.quality_plot import plot_quality
        figure = plot_quality(results, out / "scores.png")
    width = max(len(n) for n in names)
    print(f"{'store':<{width}}  " + "  ".join(f"{k:>14}" for k in SCORES) + "  episodes")
    for r in results:
        print(f"{r.name:<{width}}  " + "  ".join(f"{r.dataset[k]:>14.1f}" for k in SCORES)
              + f"  {r.details['episodes']:>8}")
        for note in r.details["notes"]:
            print(f"  note ({r.name}): {note}")
    print(f"scored {sum(r.details['episodes'] for r in results)} episodes in {seconds:.2f} s; "
          f"wrote {out / 'scores.json'}" + (f" and {figure}" if figure else ""))
    return 0
