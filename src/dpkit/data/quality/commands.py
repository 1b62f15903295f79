"""What ``dpkit score`` and ``dpkit filter`` do, without the command line.

:func:`score_stores` scores one or more stores and writes ``OUT/scores.json``,
``OUT/score_config.yaml`` and (unless ``no_figure``) ``OUT/scores.png``;
:func:`filter_command` writes the filtered store with its ``filter_config.yaml``
and scores it again. The formats are described in docs/data-quality.md.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

from dpkit.config import DpkitError, save_config
from dpkit.data.quality.config import SCORES, QualityConfig
from dpkit.data.quality.filtering import filter_store
from dpkit.data.quality.scores import QualityResult, score_store
from dpkit.outputs import check_inputs, check_output, prepare_output


@dataclass
class ScoreConfig(QualityConfig):
    """Data-quality scores (smoothness, coverage, diversity, error handling) of one or more stores."""

    data: list[str] = field(default_factory=list)
    out: str = ""
    names: list[str] = field(default_factory=list)   # labels; default: the store folder names
    no_figure: bool = False
    overwrite: bool = False                          # replace an earlier score output (only one dpkit wrote)

    def validate(self) -> None:
        super().validate()
        if not self.data:
            raise DpkitError("score needs at least one store: dpkit score DATA.zarr --out DIR")
        if not self.out:
            raise DpkitError("score needs --out DIR")
        if self.names and len(self.names) != len(self.data):
            raise DpkitError(f"--names has {len(self.names)} labels for {len(self.data)} stores")


def store_names(paths: list[str], names: list[str]) -> list[str]:
    """One label per store: ``names`` or the folder names, made unique with ``-2``, ``-3``..."""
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


def score_stores(cfg: ScoreConfig) -> tuple[dict, list[QualityResult], Path | None]:
    """Score ``cfg.data`` and write the outputs into ``cfg.out``.

    Returns the ``scores.json`` document, the results (in ``cfg.data`` order) and the
    figure's path (None with ``no_figure``). One store: the document is that store's
    ``{"store", "dataset", "episodes", "details"}``; several:
    ``{"stores": {name: <one-store object>}, "order": [names]}``.
    """
    out = Path(cfg.out)
    check_output(out, "score", cfg.overwrite, inputs=cfg.data)
    names = store_names(cfg.data, cfg.names)
    results = [score_store(path, cfg, name=name) for path, name in zip(cfg.data, names)]
    prepare_output(out, "score", cfg.overwrite, inputs=cfg.data)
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
        from dpkit.data.quality.plot import plot_quality
        figure = plot_quality(results, out / "scores.png")
    return doc, results, figure


@dataclass
class FilterConfig(QualityConfig):
    """Write a new store without the worst episodes by one data-quality score."""

    data: str = ""
    out: str = ""
    drop_worst: str = ""
    by: str = "smoothness"
    drop_start_box: tuple[float, float, float, float] | None = None
    progress: bool = True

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


def filter_command(cfg: FilterConfig) -> dict:
    """Write ``cfg.out`` from ``cfg.data`` (see :func:`filter_store`), save
    ``filter_config.yaml`` beside its data and score the new store.

    Returns :func:`filter_store`'s summary with ``scores_after``, the dataset scores
    of the new store, added.
    """
    check_inputs(cfg.out, [cfg.data])            # filter never overwrites (filter_store refuses)
    summary = filter_store(cfg.data, cfg.out, cfg.by, cfg.drop_worst, cfg, progress=cfg.progress,
                           start_box=cfg.drop_start_box)
    save_config(cfg, os.path.join(cfg.out, "filter_config.yaml"))
    summary["scores_after"] = score_store(cfg.out, cfg).dataset
    return summary
