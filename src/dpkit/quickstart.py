"""``dpkit quickstart``: the whole chain on a small default, on a CPU in minutes.

record (the grid expert by default, state observations) -> train (tiny preset) -> distill (to one
step) -> evaluate (teacher at K = 10, student at its step count, same seeded
episodes; the first ``videos`` episodes of teacher and student filmed) -> HTML report,
with those videos. Every stage writes its usual outputs under ``--out``.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

from dpkit.config import DpkitError, from_dict, save_config


@dataclass
class QuickstartConfig:
    """Record, train, distill, evaluate and report on a small default."""

    out: str = "quickstart"
    demos: int = 100
    # the scripted expert of the demonstrations: grid trains the better policy at this budget
    # (docs/policy.md, "The quickstart's expert": +20 points over smooth, 3 training seeds)
    expert: str = "grid"
    train_steps: int = 3000
    distill_method: str = "progressive"
    # progressive 4 -> 2 -> 1 at 60 iterations a stage (the first twice): its students 75.3 % against
    # 69.0 % for the former 16 -> 1 at 250, in 25 s instead of ~200 s (docs/distillation.md, "The
    # quickstart's distillation budget": 3 teachers, 200 episodes each)
    distill_steps_per_stage: int = 60
    distill_start_steps: int = 4
    episodes: int = 50
    videos: int = 1                 # episode videos of the teacher (K=10) and the student, in the report
    seed: int = 0
    workers: int = 2
    device: str = "auto"           # training, distillation and evaluation (dpkit.policy.base.resolve_device)
    progress: bool = True
    train_overrides: dict = field(default_factory=dict)
    distill_overrides: dict = field(default_factory=dict)

    def validate(self) -> None:
        if self.demos < 2 or self.train_steps < 1 or self.episodes < 1 or self.videos < 0:
            raise DpkitError("demos >= 2, train_steps >= 1, episodes >= 1 and videos >= 0 are needed")
        from dpkit.record.recorder import SCRIPTED
        if self.expert not in SCRIPTED:
            raise DpkitError(f"--expert {self.expert!r}: the quickstart records with a scripted expert "
                             f"({', '.join(SCRIPTED)})")
        from dpkit.policy.base import resolve_device
        resolve_device(self.device)


def quickstart(cfg: QuickstartConfig) -> dict:
    from dpkit.config import merge
    from dpkit.data.store import EpisodeStore
    from dpkit.distill.config import DistillConfig
    from dpkit.distill.run import distill
    from dpkit.eval.config import EvalConfig
    from dpkit.eval.evaluate import evaluate
    from dpkit.policy.train import train
    from dpkit.policy.train_config import train_config
    from dpkit.record.recorder import RecordConfig, record
    from dpkit.report.report import ReportConfig, write_report

    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    save_config(cfg, out / "quickstart_config.yaml")
    times = {}

    def stage(name):
        print(f"\n== {name}", flush=True)
        return time.perf_counter()

    t = stage(f"record {cfg.demos} {cfg.expert} demonstrations")
    data = out / "demos.zarr"
    recorded = (EpisodeStore.open(data).attrs.get("recordings") or [{}])[0] if data.exists() else {}
    if recorded.get("expert", cfg.expert) != cfg.expert:
        raise DpkitError(f"{data} holds demonstrations of another expert than --expert {cfg.expert}; "
                         f"use another --out")
    if not data.exists():
        s = record(RecordConfig(out=str(data), expert=cfg.expert, episodes=cfg.demos, seed=cfg.seed,
                                workers=cfg.workers, progress=cfg.progress))
        print(f"expert success {s['successes']}/{s['attempts']}")
    times["record_s"] = time.perf_counter() - t

    t = stage(f"train the tiny state policy ({cfg.train_steps} steps)")
    run = out / "teacher"
    tcfg = train_config(merge({"data": str(data), "out": str(run), "seed": cfg.seed, "progress": cfg.progress,
                               "device": cfg.device, "preset": "tiny", "train": {"steps": cfg.train_steps}},
                              cfg.train_overrides))
    if not (run / "policy" / "policy.json").exists() or _steps(run) < cfg.train_steps:
        if (run / "train_state").exists():
            tcfg.resume = str(run)             # an interrupted quickstart goes on where it stopped
        else:
            tcfg.overwrite = True              # its own unfinished run (only a dpkit training is replaced)
        train(tcfg)
    times["train_s"] = time.perf_counter() - t

    t = stage(f"distill to one step ({cfg.distill_method})")
    student = out / "student"
    dcfg = from_dict(DistillConfig, merge({"teacher": str(run), "out": str(student), "method": cfg.distill_method,
                                           "steps_per_stage": cfg.distill_steps_per_stage,
                                           "start_steps": cfg.distill_start_steps, "seed": cfg.seed,
                                           "device": cfg.device, "progress": cfg.progress, "overwrite": True}, cfg.distill_overrides))
    if not (student / "policy" / "policy.json").exists():        # its own unfinished one is replaced
        distill(dcfg)
    times["distill_s"] = time.perf_counter() - t

    t = stage(f"evaluate teacher (K=10) and student on {cfg.episodes} seeded episodes")
    ev = out / "eval"
    teacher_eval = evaluate(from_dict(EvalConfig, {"checkpoints": [str(run)], "steps": [10], "out": str(ev),
                                                   "episodes": cfg.episodes, "seed": cfg.seed + 1000,
                                                   "workers": cfg.workers, "names": ["teacher-k10"],
                                                   "videos": cfg.videos, "progress": cfg.progress, "device": cfg.device}))
    evaluate(from_dict(EvalConfig, {"checkpoints": [str(run)], "steps": [1], "out": str(out / "eval-teacher-k1"),
                                    "episodes": cfg.episodes, "seed": cfg.seed + 1000, "workers": cfg.workers,
                                    "names": ["teacher-k1"], "progress": cfg.progress, "device": cfg.device}))
    student_eval = evaluate(from_dict(EvalConfig, {"checkpoints": [str(student)], "out": str(out / "eval-student"),
                                                   "episodes": cfg.episodes, "seed": cfg.seed + 1000,
                                                   "workers": cfg.workers, "names": ["student"],
                                                   "videos": cfg.videos, "progress": cfg.progress, "device": cfg.device}))
    times["eval_s"] = time.perf_counter() - t

    rep = write_report(ReportConfig(results=[str(ev), str(out / "eval-teacher-k1"), str(out / "eval-student")],
                                    out=str(out / "report"), title="dpkit quickstart", overwrite=True))
    total = sum(times.values())
    print(f"\nquickstart done in {total / 60:.1f} min "
          + ", ".join(f"{k[:-2]} {v:.0f} s" for k, v in times.items()))
    for s in (teacher_eval["policies"][0], student_eval["policies"][0]):
        lo, hi = s["ci95"]
        print(f"  {s['name']:<12} success {100 * s['success_rate']:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}], "
              f"{s['latency_batch1_ms']['median'] if s['latency_batch1_ms'] else float('nan'):.1f} ms per chunk")
    print(f"report: {Path(rep['html']).resolve()}")
    result = {"times_s": times, "total_s": total, "report": str(rep["html"]),
              "policies": [{k: s.get(k) for k in ("name", "steps", "episodes", "successes", "success_rate", "ci95",
                                                  "latency_batch1_ms", "train_seconds")}
                           for s in (teacher_eval["policies"][0], student_eval["policies"][0])]}
    (out / "quickstart.json").write_text(json.dumps(result, indent=1))     # the figures of this run, for citing
    return {"report": rep["html"], "times": times}


def _steps(run: Path) -> int:
    try:
        return int(json.loads((run / "policy" / "policy.json").read_text()).get("step", 0))
    except (OSError, ValueError):
        return 0

