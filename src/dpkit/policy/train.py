"""``dpkit train``: fit a diffusion policy to a store (docs/policy.md).

AdamW (lr 1e-4, weight decay 1e-6), cosine schedule with warm-up, EMA of the weights
(Chi et al.: power 0.75, max 0.9999), batch 64, validation loss on held-out
episodes. Several GPUs through Hugging Face Accelerate
(``accelerate launch -m dpkit train ...``); one CPU process needs no setup.

Exact resume: every random draw of step ``s`` (batch order, crops, noise,
timesteps) is derived from (seed, s), so a run resumed from a checkpoint repeats
the uninterrupted run's losses. A checkpoint holds the raw weights, the EMA, the
optimiser and LR-schedule state; all tensors in safetensors, the rest in JSON.
"""

from __future__ import annotations

import copy
import json
import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from dpkit import seeding
from dpkit.config import DpkitError, first_line, save_config
from dpkit.data.store import EpisodeStore
from dpkit.policy.checkpoint import git_commit, read_weights, weights_crc, write_dir_atomically
from dpkit.policy.dataset import PolicyData
from dpkit.policy.train_config import TrainConfig, resolved
from dpkit.policy.diffusion_policy import DiffusionPolicy
from dpkit.provenance import versions

STATE_DIR = "train_state"


def _batch_windows(n_windows: int, batch: int, seed: int, step: int) -> np.ndarray:
    """Window ids of global step ``step``: epoch-wise seeded permutations, full batches."""
    per_epoch = max(1, n_windows // batch)
    epoch, b = divmod(step, per_epoch)
    perm = np.random.default_rng([seed, epoch]).permutation(n_windows)
    if n_windows < batch:
        return np.resize(perm, batch)
    return perm[b * batch:(b + 1) * batch]


def _optimizer_to_tensors(opt: torch.optim.Optimizer) -> tuple[dict[str, torch.Tensor], dict]:
    sd = opt.state_dict()
    tensors, scalars = {}, {}
    for pid, st in sd["state"].items():
        for name, value in st.items():
            if torch.is_tensor(value):
                tensors[f"opt.{pid}.{name}"] = value
            else:
                scalars[f"{pid}.{name}"] = value
    return tensors, {"param_groups": sd["param_groups"], "scalars": scalars}


def _optimizer_from_tensors(opt, tensors: dict[str, torch.Tensor], meta: dict) -> None:
    state: dict[int, dict] = {}
    for key, value in tensors.items():
        if key.startswith("opt."):
            _, pid, name = key.split(".", 2)
            state.setdefault(int(pid), {})[name] = value
    for key, value in meta["scalars"].items():
        pid, name = key.split(".", 1)
        state.setdefault(int(pid), {})[name] = value
    opt.load_state_dict({"state": state, "param_groups": meta["param_groups"]})


def _accelerate_options(device: str = "auto") -> dict:
    """Several processes and no GPU (``torchrun --nproc_per_node 2 -m dpkit train ...``):
    Accelerate makes them one gloo group only when told ``cpu=True`` -- otherwise every
    process would train alone, each on its share of the batch, all writing --out.
    ``device`` cpu keeps a GPU machine's training on the CPU; cuda:N picks the GPU of a
    single process (several processes get theirs from Accelerate, one each)."""
    import os

    from accelerate.state import PartialState
    world = int(os.environ.get("WORLD_SIZE") or 1)
    name = str(device or "auto").strip().lower()
    options = {"cpu": True} if name == "cpu" or (world > 1 and not torch.cuda.is_available()) else {}
    if PartialState._shared_state:          # Accelerate keeps one state per process: it cannot move
        have = PartialState().device
        if (name == "cpu" and have.type != "cpu") or (name not in ("auto", "cpu") and have.type == "cpu"):
            raise DpkitError(f"--device {name}: this process already trains on {have} (Accelerate keeps one "
                             f"device per process); run the training in a new process")
        return options
    if name.startswith("cuda:") and world == 1:
        from dpkit.policy.base import resolve_device
        torch.cuda.set_device(resolve_device(name))
    return options


class Trainer:
    def __init__(self, cfg: TrainConfig):
        from accelerate import Accelerator
        from diffusers.optimization import get_scheduler
        from diffusers.training_utils import EMAModel

        self.cfg = cfg
        loop = cfg.train
        if loop.threads:
            torch.set_num_threads(loop.threads)
        self.accelerator = Accelerator(**_accelerate_options(cfg.device))
        world = self.accelerator.num_processes
        if loop.batch_size % world:            # unequal shares would weigh the windows unequally
            raise DpkitError(f"train.batch_size {loop.batch_size} is not a multiple of the {world} processes")
        self.store = EpisodeStore.open(cfg.data)
        self.data = PolicyData(self.store, cfg.policy, loop.val_fraction, cfg.seed)
        if len(self.data.train_windows) == 0:
            raise DpkitError(f"store {cfg.data} gives no training windows")
        torch.manual_seed(cfg.seed)
        env_cfg = dict(self.store.attrs.get("env_config", {}))
        action_mode = self.store.attrs.get("action_mode")
        if cfg.policy.action_key == "ee_target":      # absolute EE targets, whatever was recorded
            action_mode = env_cfg["action_mode"] = "ee_abs"
        meta = {"env_config": env_cfg, "action_mode": action_mode,
                "dataset": {"path": str(cfg.data), "fingerprint": self.data.fingerprint,
                            "episodes": self.store.n_episodes, "steps": self.store.n_steps,
                            "train_episodes": len(self.data.train_episodes),
                            "val_episodes": len(self.data.val_episodes),
                            # the starts of its demonstrations: an evaluation on them is not held out
                            "episode_seeds": self.store.episode_seeds()},
                "git_commit": git_commit()}
        if self.store.attrs.get("gym"):            # recorded in a gymnasium env: eval defaults to it
            meta["gym"] = self.store.attrs["gym"]
        self.policy = DiffusionPolicy.build(cfg.policy, self.data.lowdim_dim, self.data.action_dim,
                                            self.data.normalizer, meta)
        self.model = self.policy.model
        if loop.compile:
            # In place (nn.Module.compile): the state dict keeps its keys; compiled on the first step.
            self.model.encoder.compile()
            self.model.unet.compile()
        self.optimizer = torch.optim.AdamW(self.model.parameters(), lr=loop.lr, betas=tuple(loop.betas),
                                           weight_decay=loop.weight_decay, foreach=loop.foreach)
        self.lr_schedule = get_scheduler("cosine", self.optimizer, num_warmup_steps=loop.warmup_steps,
                                         num_training_steps=loop.steps)
        self.ema = EMAModel(self.model.parameters(), decay=loop.ema_max, min_decay=0.0, update_after_step=0,
                            use_ema_warmup=True, inv_gamma=1.0, power=loop.ema_power, foreach=loop.foreach)
        self.step = 0
        self.seconds = 0.0
        self.last_loss = float("nan")
        self.last_val = float("nan")
        self.out = Path(cfg.out)
        self.ddp_model, self.optimizer = self.accelerator.prepare(self.model, self.optimizer)
        # Per-dimension normaliser scale of the low-dim input (noise is given in metres).
        self._low_scale = torch.cat([self.data.normalizer._t[k][0] for k in cfg.policy.lowdim_keys])

    # ------------------------------------------------------------ checkpoints
    def save(self) -> None:
        if not self.accelerator.is_main_process:
            return
        loop = self.cfg.train
        opt_tensors, opt_meta = _optimizer_to_tensors(self.optimizer)
        ema_sd = self.ema.state_dict()
        shadow = {f"ema.{i}": t for i, t in enumerate(ema_sd.pop("shadow_params"))}
        model = {f"model.{k}": v for k, v in self.accelerator.unwrap_model(self.ddp_model).state_dict().items()}
        tensors = {**model, **opt_tensors, **shadow}
        state = {"step": self.step, "seconds": self.seconds, "lr_schedule": self.lr_schedule.state_dict(),
                 "optimizer": opt_meta, "ema": ema_sd, "last_loss": self.last_loss, "last_val": self.last_val,
                 "steps_total": loop.steps, "tensors_crc32": weights_crc(tensors)}
        write_dir_atomically(self.out / STATE_DIR, {"state.safetensors": tensors, "state.json": state})
        # The inference policy: EMA weights.
        self.ema.store(self.model.parameters())
        self.ema.copy_to(self.model.parameters())
        self.policy.save(self.out / "policy", {"step": self.step, "train_loss": self.last_loss,
                                               "val_loss": self.last_val, "train_seconds": self.seconds,
                                               "train_steps_total": loop.steps, "versions": versions()})
        self.ema.restore(self.model.parameters())

    def load(self, run_dir: Path) -> None:
        sdir = run_dir / STATE_DIR
        if not (sdir / "state.json").is_file():
            # Killed between the two renames of write_dir_atomically: the previous checkpoint
            # is still whole under its ".old" name.
            old = sorted(run_dir.glob(f".{STATE_DIR}.old-*"), key=lambda d: d.stat().st_mtime)
            sdir = old[-1] if old and (old[-1] / "state.json").is_file() else sdir
        if not (sdir / "state.json").is_file():
            raise DpkitError(f"nothing to resume in {run_dir} (no {STATE_DIR}/state.json)")
        tensors = read_weights(sdir, "state.safetensors")
        try:
            self._load(json.loads((sdir / "state.json").read_text()), tensors)
        except DpkitError:
            raise
        except Exception as exc:  # a broken state.json: JSON, key, type and torch errors
            raise DpkitError(f"cannot resume {run_dir}: {STATE_DIR} is unreadable or incomplete "
                             f"({type(exc).__name__}: {first_line(exc)})") from None

    def _load(self, state: dict, tensors: dict[str, torch.Tensor]) -> None:
        crc = state.get("tensors_crc32")          # runs saved before it was kept have none
        if crc is not None and weights_crc(tensors) != crc:
            raise DpkitError(f"cannot resume {self.out}: {STATE_DIR}/state.safetensors fails its checksum "
                             f"(corrupted); resume from a copy or train anew")
        model_sd = {k[len("model."):]: v for k, v in tensors.items() if k.startswith("model.")}
        self.model.load_state_dict(model_sd)
        _optimizer_from_tensors(self.optimizer, tensors, state["optimizer"])
        self.lr_schedule.load_state_dict(state["lr_schedule"])
        ema_sd = dict(state["ema"])
        n = len([k for k in tensors if k.startswith("ema.")])
        ema_sd["shadow_params"] = [tensors[f"ema.{i}"] for i in range(n)]
        self.ema.load_state_dict(ema_sd)
        self.step = int(state["step"])
        self.seconds = float(state["seconds"])
        self.last_loss, self.last_val = state["last_loss"], state["last_val"]

    # ------------------------------------------------------------ loop
    @torch.no_grad()
    def validate(self) -> float:
        windows = self.data.val_windows
        if len(windows) == 0:
            return float("nan")
        sel = np.random.default_rng(12345).permutation(len(windows))[: self.cfg.train.val_windows]
        self.ema.store(self.model.parameters())
        self.ema.copy_to(self.model.parameters())
        self.model.eval()
        losses = []
        for i in range(0, len(sel), self.cfg.train.batch_size):
            images, low, act = self.data.batch(windows[sel[i:i + self.cfg.train.batch_size]])
            g = torch.Generator().manual_seed(777 + i)
            losses.append(float(self.model.loss(images, low, act, generator=g)) * len(act))
        self.ema.restore(self.model.parameters())
        self.model.train()
        return sum(losses) / len(sel)

    def run(self) -> dict:
        from tqdm import tqdm

        cfg, loop = self.cfg, self.cfg.train
        acc = self.accelerator
        main = acc.is_main_process
        writer = None
        if main:
            self.out.mkdir(parents=True, exist_ok=True)
            save_config(cfg, self.out / "train_config.yaml")
            from torch.utils.tensorboard import SummaryWriter
            writer = SummaryWriter(str(self.out / "tensorboard"), purge_step=self.step or None)
            print(f"policy: {self.policy.parameters:,} parameters "
                  f"(encoder {sum(p.numel() for p in self.model.encoder.parameters()):,}, "
                  f"U-Net {sum(p.numel() for p in self.model.unet.parameters()):,}); "
                  f"{len(self.data.train_windows)} training windows from "
                  f"{len(self.data.train_episodes)} episodes"
                  + (f"; {acc.num_processes} processes share each batch" if acc.num_processes > 1 else ""), flush=True)
        losses_path = self.out / "losses.jsonl"
        if main and losses_path.exists():          # drop the lines after the checkpoint we resume from
            kept = [ln for ln in losses_path.read_text().splitlines() if ln and json.loads(ln)["step"] <= self.step]
            losses_path.write_text("".join(ln + "\n" for ln in kept))
        log = open(losses_path, "a") if main else None
        world, rank = acc.num_processes, acc.process_index
        self.model.train()
        bar = tqdm(total=loop.steps, initial=self.step, desc="train", unit="step",
                   disable=not (cfg.progress and main))
        n_windows = len(self.data.train_windows)
        t_last = time.perf_counter()
        try:
            while self.step < loop.steps:
                step = self.step
                ids = _batch_windows(n_windows, loop.batch_size, cfg.seed, step)
                ids = ids[rank::world]
                images, low, act = self.data.batch(self.data.train_windows[ids])
                images = {k: v.to(acc.device) for k, v in images.items()}
                g = seeding.generator(cfg.seed, step, rank)
                if loop.obs_noise > 0:
                    low = low + torch.randn(low.shape, generator=g) * (loop.obs_noise * self._low_scale)
                loss = self._loss(images, low.to(acc.device), act.to(acc.device), g)
                self.optimizer.zero_grad(set_to_none=True)
                acc.backward(loss)
                self.optimizer.step()
                self.lr_schedule.step()
                self.ema.step(self.model.parameters())
                self.step += 1
                if world > 1:   # the whole batch's loss: the mean of the processes' shares (NaN stops all)
                    self.last_loss = float(acc.gather(loss.detach().reshape(1)).mean())
                else:
                    self.last_loss = float(loss.detach())
                finite = math.isfinite(self.last_loss)
                if not finite:
                    raise DpkitError(f"training diverged: the loss is {self.last_loss} at step {self.step} "
                                     f"(the last checkpoint is kept; try a lower --train.lr)")
                now = time.perf_counter()
                self.seconds += now - t_last
                t_last = now
                if main:
                    log.write(json.dumps({"step": self.step, "loss": self.last_loss}) + "\n")
                    log.flush()
                    if self.step % loop.log_every == 0:
                        writer.add_scalar("train/loss", self.last_loss, self.step)
                        writer.add_scalar("train/lr", self.lr_schedule.get_last_lr()[0], self.step)
                    bar.update(1)
                    bar.set_postfix(loss=f"{self.last_loss:.4f}")
                if self.step % loop.val_every == 0 or self.step == loop.steps:
                    self.last_val = self.validate()
                    if main and not math.isnan(self.last_val):
                        writer.add_scalar("val/loss", self.last_val, self.step)
                if self.step % loop.ckpt_every == 0 or self.step == loop.steps:
                    acc.wait_for_everyone()
                    self.save()
                    t_last = time.perf_counter()
        finally:
            bar.close()
            if log:
                log.close()
            if writer:
                writer.close()
        return {"out": str(self.out), "main_process": main, "steps": self.step, "train_loss": self.last_loss,
                "val_loss": self.last_val,
                "train_seconds": self.seconds, "parameters": self.policy.parameters,
                "samples_per_second": self.step * loop.batch_size / max(self.seconds, 1e-9)}

    def _loss(self, images, low, act, generator):
        # Through the (possibly DDP-wrapped) module's forward, so gradients are synced.
        return self.ddp_model(images, low, act, generator=generator)


def train(cfg: TrainConfig) -> dict:
    from accelerate import PartialState

    from dpkit.outputs import check_output, prepare_output

    cfg = resolved(cfg)
    if not cfg.resume:
        # A new run: an existing --out is refused (or, with --overwrite, replaced if it is an
        # earlier dpkit training); every process checks before the main one changes anything.
        state = PartialState(**_accelerate_options(cfg.device))
        check_output(cfg.out, "train", cfg.overwrite, inputs=[cfg.data])
        state.wait_for_everyone()
        if state.is_main_process:
            prepare_output(cfg.out, "train", cfg.overwrite, inputs=[cfg.data])
        state.wait_for_everyone()
    if cfg.seeds:
        return train_seeds(cfg)
    trainer = Trainer(cfg)
    if cfg.resume:
        # Resume only on the store the run started on (its saved policy records the fingerprint).
        try:
            saved = json.loads((Path(cfg.resume) / "policy" / "policy.json").read_text())
            saved = (saved.get("dataset") or {}).get("fingerprint")
        except (OSError, ValueError, AttributeError):
            saved = None             # no policy saved yet: nothing to compare with
        if saved and saved != trainer.data.fingerprint:
            raise DpkitError(f"cannot resume {cfg.resume}: the store {cfg.data} changed since the run started "
                             f"(fingerprint {trainer.data.fingerprint}, the run's {saved}); "
                             f"train a new run with another --out")
        trainer.load(Path(cfg.resume))
    return trainer.run()


def train_seeds(cfg: TrainConfig) -> dict:
    """One run per seed, one after the other, into ``OUT/seed-<s>/`` (each a complete run
    with its own config, checkpoints and exact resume). With ``resume`` every seed run
    that has saved state goes on from it; the others start."""
    from accelerate import PartialState

    out = Path(cfg.out)
    main = PartialState(**_accelerate_options(cfg.device)).is_main_process    # several processes: each runs every seed
    if main:
        out.mkdir(parents=True, exist_ok=True)
        save_config(cfg, out / "train_config.yaml")
    runs = []
    for seed in cfg.seeds:
        run_dir = out / f"seed-{seed}"
        resume = str(run_dir) if cfg.resume and (run_dir / STATE_DIR / "state.json").is_file() else ""
        sub = replace(cfg, seed=seed, seeds=(), out=str(run_dir), resume=resume,
                      policy=copy.deepcopy(cfg.policy), train=copy.deepcopy(cfg.train))
        if main:
            print(f"seed {seed}: {run_dir}", flush=True)
        runs.append({"seed": seed, **train(sub)})
    losses = [r["train_loss"] for r in runs]
    return {"out": str(out), "main_process": main, "seeds": list(cfg.seeds), "runs": runs, "steps": runs[-1]["steps"],
            "train_seconds": sum(r["train_seconds"] for r in runs),
            "train_loss_mean": float(np.mean(losses)), "train_loss_std": float(np.std(losses))}
