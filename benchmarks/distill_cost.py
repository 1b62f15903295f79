"""Distillation cost re-measured in one run: the student's distillation against its teacher's training.

    python benchmarks/distill_cost.py RUN [RUN ...] [--student student] [--teacher teacher]
        [--short 300] [--long 1300] [--out benchmarks/results/distill_cost.json]

Table 5.4's cost goal (distillation <= 10 % of the teacher's training) divides two timings an
experiment took hours apart; on this shared 2-core machine the speed can change between them.
This script times both again in one run, for each RUN folder of ``dpkit experiment``:

* the student's distillation as the recipe ran it (``RUN/STUDENT/distill_config.yaml``, to a
  scratch folder), whole;
* the teacher's training (``RUN/TEACHER/train_config.yaml``) for ``--short`` and ``--long``
  steps, whose difference gives seconds per step and whose intercept the fixed cost (loading,
  validation, checkpoints); the full training is estimated as fixed + steps x per-step.

The order is short training, distillation, long training, so a drift of the machine's speed
falls on both sides. Each figure is written beside the experiment's own timings from
``RUN/experiment_log.json``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

from dpkit.provenance import versions


def timed(cmd: list[str]) -> float:
    t = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t


def logged_seconds(run: Path, name: str) -> float | None:
    log = json.loads((run / "experiment_log.json").read_text())
    return next((s["seconds"] for s in log["steps"] if s["name"] == name), None)


def configured_steps(cfg: Path) -> int:
    steps = (yaml.safe_load(cfg.read_text()) or {}).get("train", {}).get("steps")
    if not isinstance(steps, int):
        raise SystemExit(f"{cfg}: no train.steps")
    return steps


def measure(run: Path, teacher: str, student: str, short: int, long: int) -> dict:
    tcfg, dcfg = run / teacher / "train_config.yaml", run / student / "distill_config.yaml"
    for f in (tcfg, dcfg):
        if not f.exists():
            raise SystemExit(f"{f}: not found (is {run} a dpkit experiment folder?)")
    full = configured_steps(tcfg)
    dp = [sys.executable, "-m", "dpkit"]
    with tempfile.TemporaryDirectory() as tmp:
        def train(n: int) -> float:
            return timed(dp + ["train", "--config", str(tcfg), "--out", f"{tmp}/t{n}", "--overwrite",
                               "--progress", "false", "--train.steps", str(n)])
        t_short = train(short)
        d = timed(dp + ["distill", "--config", str(dcfg), "--out", f"{tmp}/s", "--overwrite", "--progress", "false"])
        t_long = train(long)
    per_step = (t_long - t_short) / (long - short)
    fixed = max(0.0, t_short - short * per_step)
    est = fixed + full * per_step
    logged_t, logged_d = logged_seconds(run, teacher), logged_seconds(run, student)
    return {"run": str(run), "teacher_steps": full,
            "train_short": {"steps": short, "seconds": t_short}, "train_long": {"steps": long, "seconds": t_long},
            "train_seconds_per_step": per_step, "train_fixed_seconds": fixed,
            "train_seconds_estimated": est, "distill_seconds": d, "cost_fraction": d / est,
            "logged": {"train_seconds": logged_t, "distill_seconds": logged_d,
                       "cost_fraction": (logged_d / logged_t) if logged_t and logged_d else None}}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", type=Path)
    ap.add_argument("--teacher", default="teacher")
    ap.add_argument("--student", default="student")
    ap.add_argument("--short", type=int, default=300)
    ap.add_argument("--long", type=int, default=1300)
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args(argv)
    if a.long <= a.short:
        raise SystemExit("--long must exceed --short")
    rows = []
    for run in a.runs:
        r = measure(run, a.teacher, a.student, a.short, a.long)
        rows.append(r)
        lg = r["logged"]
        print(f"{run}: distillation {r['distill_seconds']:.0f} s / teacher ~{r['train_seconds_estimated']:.0f} s "
              f"({r['train_seconds_per_step'] * 1000:.1f} ms/step x {r['teacher_steps']} + "
              f"{r['train_fixed_seconds']:.0f} s) = {100 * r['cost_fraction']:.1f} %"
              + (f"   [experiment's own: {lg['distill_seconds']:.0f} / {lg['train_seconds']:.0f} s = "
                 f"{100 * lg['cost_fraction']:.1f} %]" if lg["cost_fraction"] else ""), flush=True)
    out = {"what": "Table 5.4's distillation cost re-timed in one run: the student's distillation whole, the "
                   "teacher's training estimated from two shorter trainings of its own config",
           "command": "python benchmarks/distill_cost.py " + " ".join(str(r) for r in a.runs),
           "goal": "distillation <= 10 % of the teacher's training", "rows": rows, "versions": versions()}
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
