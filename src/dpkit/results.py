"""The machine-readable results of an experiment (``OUT/results.json``, issue 31).

``dpkit experiment`` writes it at the end of each run: for each evaluation step, each policy's
success count, rate and Wilson interval, its latency, training and distillation time,
failure modes and the success of every episode in order (``episode_success``, a string
of 0/1, so that two policies of one file can be compared pair by pair); each score step's
dataset scores per store (``scores``); the groups of
training seeds with mean ± sd and the pooled interval; each step's wall time; the
versions and the git commit. ``--publish DIR`` copies it to
``DIR/<experiment>-<size>.json`` (``benchmarks/results`` in this repository), where
``scripts/render_results.py`` renders tables from it.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from dpkit.eval.episodes import read_episodes
from dpkit.eval.summary import write_json
from dpkit.provenance import versions

FORMAT = "dpkit-experiment-results"
_KEEP = ("name", "checkpoint", "kind", "steps", "sampler", "episodes", "successes", "success_rate", "ci95",
         "crashed", "train_seconds", "parameters", "execution", "failure_modes", "training_starts")


def _policy(summary: dict, folder: Path) -> dict:
    out = {k: summary.get(k) for k in _KEEP}
    lat = summary.get("latency_ms") or {}
    out["latency_ms"] = {k: lat.get(k) for k in ("mean", "median", "p95")} if lat else None
    sim = summary.get("sim_latency_ms") or {}
    out["sim_latency_ms"] = {k: sim.get(k) for k in ("mean", "p95")} if sim else None
    dist = summary.get("distillation") or {}
    out["distill_seconds"] = dist.get("seconds")
    records = sorted(read_episodes(folder / summary["name"] / "episodes.jsonl"), key=lambda r: r["episode"])
    out["episode_success"] = "".join("1" if r["success"] else "0" for r in records)
    return out


def eval_results(folder: Path) -> dict:
    """The results of one ``dpkit eval`` folder."""
    summ = json.loads((Path(folder) / "summary.json").read_text())
    return {"episodes": summ["episodes"], "seed": summ["seed"], "group": summ["group"],
            "policies": [_policy(p, Path(folder)) for p in summ["policies"]],
            "seed_groups": list(summ.get("seed_groups") or [])}


def score_results(folder: Path) -> dict:
    """The dataset scores of one ``dpkit score`` folder: ``{store: {"episodes": n, <score>: value}}``."""
    doc = json.loads((Path(folder) / "scores.json").read_text())
    stores = doc["stores"] if "stores" in doc else {Path(str(doc.get("store", "data"))).stem: doc}
    return {name: {"episodes": len(one.get("episodes") or []), **one["dataset"]} for name, one in stores.items()}


def write_results(out: Path, experiment: str, size: str, variables: dict, log: dict,
                  evals: dict[str, Path], publish: str = "", stem: str = "",
                  scores: dict[str, Path] | None = None) -> Path:
    """``out/results.json`` of an experiment (atomically); with ``publish`` also its copy
    ``publish/<stem>.json`` (default stem ``<experiment>-<size>``). Returns the written file."""
    from dpkit.policy.checkpoint import git_commit
    doc = {"format": FORMAT, "experiment": experiment, "size": size, "vars": variables,
           "steps": [{k: s[k] for k in ("kind", "name", "seconds", "skipped")} for s in log.get("steps", [])],
           "evaluations": {name: eval_results(path) for name, path in evals.items()
                           if (path / "summary.json").is_file()},
           "scores": {name: score_results(path) for name, path in (scores or {}).items()
                      if (path / "scores.json").is_file()},
           "versions": versions(), "git_commit": git_commit()}
    path = Path(out) / "results.json"
    write_json(path, doc)
    if publish:
        dest = Path(publish)
        dest.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(path, dest / f"{stem or f'{experiment}-{size}'}.json")
    return path
