"""The numbers of an evaluation: one summary per policy (``DIR/<policy>/summary.json``)
and the evaluation's ``DIR/summary.json`` (fields: docs/evaluation.md)."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

from dpkit.envs.config import PushCubeConfig
from dpkit.eval.config import EvalConfig, Entry
from dpkit.eval.failures import failure_modes
from dpkit.eval.heldout import heldout_summary
from dpkit.eval.seeds import seed_groups
from dpkit.policy.base import corrects_seam, resolve_device
from dpkit.policy.checkpoint import sampling_of, size_mb
from dpkit.provenance import versions
from dpkit.stats import latency_summary, wilson_interval


def finite_json(obj):
    """``obj`` with every NaN/inf float replaced by None (JSON has no NaN: a bare ``NaN``
    is not valid JSON and strict readers refuse the file)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite_json(v) for v in obj]
    return obj


def json_text(obj, indent: int = 1) -> str:
    """Valid JSON of ``obj``: non-finite numbers as null."""
    return json.dumps(finite_json(obj), indent=indent, allow_nan=False)


def summarize(entry: Entry, records: list[dict], bench: dict, elapsed: float, env_cfg: PushCubeConfig,
              cfg: EvalConfig) -> dict:
    """The summary of one policy's ``records`` (its episodes, in order)."""
    import numpy as np
    n = len(records)
    succ = sum(r["success"] for r in records)
    lo, hi = wilson_interval(succ, n)
    lat = [x for r in records for x in r.get("latencies_ms", [])]
    ran = [r for r in records if not r.get("crashed")]
    total_steps = sum(r["steps"] for r in ran)
    meta = entry.meta
    sampler, default_steps = sampling_of(meta)
    mean = (lambda xs: float(np.mean(xs)) if len(xs) else float("nan"))
    seam = corrects_seam(cfg.reanchor, cfg.execution, getattr(env_cfg, "action_mode", None))
    return {
        "name": entry.name, "checkpoint": entry.checkpoint, "kind": meta.get("kind", "diffusion"),
        "steps": entry.steps or default_steps, "sampler": cfg.sampler or sampler, "samples": cfg.samples,
        # where the network ran: this evaluation's choice for a checkpoint, the server's for a served one
        **({"device": None, "precision": None, "engine": None} if entry.served else
           {"device": str(resolve_device(cfg.device)), "precision": cfg.precision, "engine": cfg.engine}),
        "episodes": n, "successes": succ, "success_rate": succ / n if n else float("nan"),
        "ci95": [lo, hi], "crashed": sum(1 for r in records if r.get("crashed")),
        # episodes starting where a demonstration of the policy's store did, and the rest (dpkit.eval.heldout)
        "training_starts": heldout_summary(records, meta),
        "latency_ms": latency_summary(np.asarray(lat) / 1000.0),
        "latency_batch1_ms": bench or None,
        "mean_batch": mean([b for r in ran for b in r.get("batch", [])]),
        "episode_wall_s": mean([r["wall_time"] for r in ran]),
        "episode_sim_s": mean([r["sim_time"] for r in ran]),
        "trajectory_steps": mean([r["steps"] for r in ran]),
        "trajectory_steps_success": mean([r["steps"] for r in ran if r["success"]]),
        "cube_path_m": mean([r["cube_path"] for r in ran]),
        # why the failed episodes failed (dpkit.eval.failures); None without logged paths
        "failure_modes": (failure_modes(records, env_cfg.target, env_cfg.cube_size)
                          if isinstance(env_cfg, PushCubeConfig) else None),
        "nfe_per_call": (sum(r["nfe"] for r in ran) / max(1, sum(r["calls"] for r in ran))),
        "steps_per_second": total_steps / elapsed if elapsed > 0 else float("nan"),
        "eval_seconds": elapsed,
        "parameters": meta.get("parameters"),
        "checkpoint_mb": entry.served.get("checkpoint_mb") if entry.served else size_mb(entry.checkpoint),
        "train_loss": meta.get("train_loss"), "val_loss": meta.get("val_loss"),
        "train_seconds": meta.get("train_seconds"),
        "train_step": meta.get("step"), "train_steps_total": meta.get("train_steps_total"),
        "distillation": meta.get("distillation"),
        "env": {"time_limit_s": env_cfg.time_limit_s, "latency": env_cfg.latency,
                "fixed_latency_s": env_cfg.fixed_latency_s,
                "latency_profile": getattr(env_cfg, "latency_profile", None), "max_steps": env_cfg.max_steps},
        "execution": cfg.execution,
        "rtc_finish": cfg.rtc_finish if cfg.execution == "rtc" else None,
        "reanchor": seam,
        "seam_spread": seam and bool(cfg.seam_spread),
        "held_s": mean([r.get("held_s", 0.0) for r in ran]),      # per episode: robot held for policy calls
        # simulated seconds per call (time-critical runs; none when calls cost the clock nothing)
        "sim_latency_ms": (latency_summary(np.asarray([x for r in ran for x in r.get("sim_latencies_ms", [])]) / 1000.0)
                           if any(r.get("sim_latencies_ms") for r in ran) else None),
        "workers": cfg.workers, "group": cfg.group,
        "vary": list(cfg.vary),
        "train_vary": list((meta.get("env_config") or {}).get("vary") or []),
        "versions": versions(),
        **({"served": {k: entry.served.get(k) for k in ("address", "checkpoint", "dpkit", "protocol")}}
           if entry.served else {}),      # evaluated through a policy server (docs/policy-server.md)
    }


def write_summary(path: Path, cfg: EvalConfig, summaries: list[dict]) -> None:
    """``path`` (the evaluation's summary.json) with every policy's summary, written atomically."""
    doc = {"format": "dpkit-eval", "episodes": cfg.episodes, "seed": cfg.seed, "group": cfg.group,
           "policies": summaries, "seed_groups": seed_groups(summaries)}
    write_json(path, doc)


def write_json(path: Path, obj) -> None:
    """``path`` with the valid JSON of ``obj`` (:func:`json_text`), written atomically."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json_text(obj))
    os.replace(tmp, path)
