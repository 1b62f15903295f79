"""``dpkit distill``: load a teacher, run a method, save the student (docs/distillation.md).

Every student records its method, stage log, distillation time (wall seconds of
the distillation itself) and final loss in its checkpoint, beside the teacher's
provenance.
"""

from __future__ import annotations

import copy
import time
from pathlib import Path

import torch

from dpkit.config import DpkitError, save_config, to_dict
from dpkit.data.store import EpisodeStore
from dpkit.distill.config import DistillConfig
from dpkit.distill.consistency import consistency_distill
from dpkit.distill.core import store_batches
from dpkit.distill.progressive import progressive, step_chain
from dpkit.distill.temperature import temperature_distill, temperature_schedule
from dpkit.outputs import prepare_output
from dpkit.policy.base import resolve_device
from dpkit.policy.checkpoint import git_commit, nonfinite_key, resolve
from dpkit.policy.dataset import PolicyData
from dpkit.policy.diffusion_policy import DiffusionPolicy, load_diffusion_policy
from dpkit.provenance import versions


def student_sampling(cfg: DistillConfig) -> tuple[str, int]:
    """How a student of ``cfg.method`` samples by default: (sampler name, steps)."""
    if cfg.method == "progressive":
        return "ddim_grid", step_chain(cfg)[-1]
    if cfg.method in ("temperature", "staged"):
        return "ddim_grid", cfg.eval_steps
    return "consistency", cfg.cd_steps


def set_sampling(model, sampler: str, steps: int) -> None:
    """Write a student's sampler and default steps into its config: the one place a
    policy keeps them (:mod:`dpkit.policy.samplers`)."""
    model.cfg.diffusion.sampler = sampler
    model.cfg.diffusion.inference_steps = int(steps)


def distill_model(teacher: DiffusionPolicy, batches, per_epoch: int, cfg: DistillConfig, log=print,
                  on_stage=None):
    """Run ``cfg.method`` on the teacher's model; returns (student model, stage records),
    the student's config naming how it samples."""
    iters = cfg.steps_per_stage or max(1, int(round(cfg.epochs_per_stage * cfg.epochs_scale * per_epoch)))
    model = teacher.model
    if cfg.method == "progressive":
        student, records = progressive(model, batches, iters, cfg, log, on_stage=on_stage)
    elif cfg.method in ("temperature", "staged"):
        stages = temperature_schedule(cfg, iters) if cfg.method == "temperature" else cfg.schedule
        student, records = temperature_distill(model, batches, stages, per_epoch, cfg, log)
    else:
        student, records = consistency_distill(model, batches, iters, cfg, log)
    set_sampling(student, *student_sampling(cfg))
    return student, records


def on_device(batches, device: torch.device):
    """The batch function ``batches`` with its tensors moved to ``device`` (they are built
    on the CPU, from the store)."""
    def moved(step: int, generator: torch.Generator):
        images, low, actions = batches(step, generator)
        return ({k: v.to(device, non_blocking=True) for k, v in images.items()},
                low.to(device, non_blocking=True), actions.to(device, non_blocking=True))
    return moved


def check_finite(model: torch.nn.Module, what: str) -> None:
    """Refuse to save a model whose weights hold NaN or inf (a diverged run)."""
    key = nonfinite_key(model.state_dict())
    if key is not None:
        raise DpkitError(f"distillation diverged: the {what}'s weights hold NaN or inf ('{key}'); "
                         f"it is not saved (try a lower --lr)")


def distill(cfg: DistillConfig) -> dict:
    cfg.validate()
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    teacher = load_diffusion_policy(cfg.teacher)
    if teacher.sampler == "consistency":
        raise DpkitError("the teacher must be a diffusion policy (not a consistency student)")
    data_path = cfg.data or (teacher.meta.get("dataset") or {}).get("path")
    if not data_path or not Path(data_path).exists():
        raise DpkitError(f"teacher's training store not found ({data_path}); pass --data DATA.zarr")
    store = EpisodeStore.open(data_path)
    data = PolicyData(store, teacher.cfg, val_fraction=0.0, seed=cfg.seed)
    batches, per_epoch = store_batches(data, teacher.normalizer, cfg.batch_size, cfg.seed)
    device = resolve_device(cfg.device)
    if device.type != "cpu":
        teacher.to(device)
        batches = on_device(batches, device)
    torch.manual_seed(cfg.seed)
    print(f"distilling {resolve(cfg.teacher)} ({teacher.parameters:,} parameters) by '{cfg.method}' "
          f"on {data_path}, on {device}", flush=True)
    out = prepare_output(cfg.out, "distill", cfg.overwrite, inputs=[cfg.teacher, data_path])
    t0 = time.perf_counter()
    history: list[dict] = []

    def student_meta(records, seconds):
        meta = copy.deepcopy(teacher.meta)
        meta.update({"git_commit": git_commit(), "versions": versions(),
                     "distillation": {"method": cfg.method, "seconds": seconds, "final_loss": records[-1]["loss"],
                                      "stages": records, "teacher": str(resolve(cfg.teacher)),
                                      "teacher_train_seconds": teacher.meta.get("train_seconds"),
                                      "config": to_dict(cfg)}})
        return meta

    def on_stage(model, steps, record):
        # Every stage of a progressive chain is a student of its own (e.g. the 2-step one).
        history.append(record)
        check_finite(model, f"{steps}-step student")
        snapshot = copy.deepcopy(model)
        set_sampling(snapshot, "ddim_grid", steps)
        meta = student_meta(list(history), time.perf_counter() - t0)
        DiffusionPolicy(snapshot.cfg, snapshot, teacher.normalizer, meta).save(out / f"steps-{steps}")

    student_model, records = distill_model(teacher, batches, per_epoch, cfg, on_stage=on_stage)
    seconds = time.perf_counter() - t0
    check_finite(student_model, "student")
    student = DiffusionPolicy(student_model.cfg, student_model, teacher.normalizer, student_meta(records, seconds))
    student.save(out / "policy")
    save_config(cfg, out / "distill_config.yaml")
    share = None
    if teacher.meta.get("train_seconds"):
        share = 100.0 * seconds / float(teacher.meta["train_seconds"])
    return {"out": str(out / "policy"), "method": cfg.method, "seconds": seconds,
            "final_loss": records[-1]["loss"], "default_steps": student.default_steps, "stages": records,
            "percent_of_teacher_training": share}
