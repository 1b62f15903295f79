"""A diffusion policy's chunk as one ONNX graph, and the policy that runs it.

``export_onnx(CKPT, steps=K, out=DIR)`` writes the whole computation of one chunk at a
fixed K — normalise the low-dimensional features and the images, encode them, run the K
denoising steps of the policy's sampler with their schedule folded in as constants, and
unnormalise — as ``DIR/policy.onnx``, beside a ``DIR/policy.json`` that is the checkpoint's
own (config, normaliser, env, provenance) with ``kind: "onnx"`` and the export's facts. The
noise is an input (``noise``: one (B, T, A) draw per draw the sampler makes: 1 for DDIM, K for
multistep consistency, 1 + the steps with t > 0 for the stochastic DDPMs), so the caller keeps
dpkit's per-episode seeded generators and an exported policy samples the same chunks as the
eager one (``parity`` checks it).

:class:`OnnxPolicy` runs the graph with ONNX Runtime behind the common policy interface,
so ``dpkit eval DIR`` evaluates it like any checkpoint. It samples at its exported K only,
and takes no real-time-chunking guidance (``rtc`` runs as ``async`` for it).

Needs the optional packages ``onnx`` (export) and ``onnxruntime`` (running):
``pip install "dpkit[onnx]"``.
"""

from __future__ import annotations

import io
import json
import time
import warnings
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn

from dpkit.config import DpkitError, from_dict, to_dict
from dpkit.policy.base import Policy
from dpkit.policy.checkpoint import META, resolve, write_dir_atomically
from dpkit.policy.diffusion_policy import DiffusionPolicy, load_diffusion_policy
from dpkit.policy.features import lowdim_feature
from dpkit.policy.normalizer import Normalizer
from dpkit.policy.samplers import consistency_fn

GRAPH = "policy.onnx"
SAMPLERS = ("ddim_grid", "ddim", "consistency", "ddpm", "ddpm_trailing")
DDPM = ("ddpm", "ddpm_trailing")
OPSET = 17
PARITY_TOL = 1e-4          # max |action difference| against eager that an export may have


def _need(module: str):
    try:
        return __import__(module)
    except ImportError:
        raise DpkitError(f"the ONNX engine needs the package '{module}': pip install \"dpkit[onnx]\"") from None


class ChunkGraph(nn.Module):
    """``forward(lowdim, *images, noise) -> actions``: one chunk of ``policy`` at ``steps``.

    ``lowdim``: (B, To, D) float32 features (:func:`dpkit.policy.features.lowdim_feature`
    of each low-dimensional key, concatenated in the config's order, not normalised);
    each image: (B, To, H, W, C) uint8, in ``policy.image_keys`` order; ``noise``:
    (draws, B, T, A) float32 standard normal. Returns unnormalised (B, T, A) actions.
    """

    def __init__(self, policy: DiffusionPolicy, steps: int):
        super().__init__()
        if policy.sampler not in SAMPLERS:
            raise DpkitError(f"the ONNX export supports the samplers {', '.join(SAMPLERS)}; this policy samples "
                             f"with '{policy.sampler}' (export it with another: --sampler ddim_grid)")
        self.model = policy.model
        self.sampler = policy.sampler
        self.steps = int(steps)
        cfg, norm = policy.cfg, policy.normalizer
        self.image_keys = tuple(policy.image_keys)
        scales, offsets = zip(*(norm._t[k] for k in cfg.lowdim_keys)) if cfg.lowdim_keys else ((), ())
        self.register_buffer("low_scale", torch.cat(scales) if scales else torch.zeros(0))
        self.register_buffer("low_offset", torch.cat(offsets) if offsets else torch.zeros(0))
        a_scale, a_offset = norm._t[cfg.action_key]
        self.register_buffer("act_scale", a_scale.clone())
        self.register_buffer("act_offset", a_offset.clone())
        if self.sampler == "ddim":                 # diffusers' trailing DDIM: t -> t - T // K
            sched = self.model.scheduler("ddim")
            sched.set_timesteps(self.steps)
            T = cfg.diffusion.num_train_timesteps
            self.times = [int(t) for t in sched.timesteps]
            self.prev = [t - T // self.steps for t in self.times]
        elif self.sampler in DDPM:               # diffusers' DDPM on its own grid (leading or trailing)
            sched = self.model.scheduler(self.sampler)
            sched.set_timesteps(self.steps)
            self.times = [int(t) for t in sched.timesteps]
            self.prev = [int(sched.previous_timestep(t)) for t in sched.timesteps]
        else:
            self.times = self.model.grid(self.steps)
            self.prev = self.times[1:] + [-1]
        self.sigma_data = float(cfg.diffusion.sigma_data)

    @property
    def draws(self) -> int:
        """Noise draws per chunk: the consistency sampler re-noises at every step after the first,
        DDPM adds noise after every step at t > 0 (diffusers draws it after the initial noise)."""
        if self.sampler in DDPM:
            return 1 + sum(t > 0 for t in self.times)
        return self.steps if self.sampler == "consistency" else 1

    def _ddpm_coefficients(self, t: int, t_prev: int) -> tuple[float, float, float]:
        """diffusers' DDPM step t -> t_prev (fixed_small variance) as x_prev = c_x0 * x0 + c_x * x
        + std * noise, from the predicted clean chunk x0; the noise is added only where t > 0."""
        a_t, a_prev = float(self.model.alpha_bar(t)), float(self.model.alpha_bar(t_prev))
        beta = 1.0 - a_t / a_prev
        std = max((1 - a_prev) / (1 - a_t) * beta, 1e-20) ** 0.5
        return a_prev ** 0.5 * beta / (1 - a_t), (a_t / a_prev) ** 0.5 * (1 - a_prev) / (1 - a_t), std

    def forward(self, lowdim: torch.Tensor, *rest: torch.Tensor) -> torch.Tensor:
        *imgs, noise = rest
        m = self.model
        low = lowdim * self.low_scale + self.low_offset
        # Normalizer.images with the axes spelled out (the exporter writes movedim's -1 into the graph)
        images = {k: x.to(torch.float32).permute(0, 1, 4, 2, 3) * (2.0 / 255.0) - 1.0
                  for k, x in zip(self.image_keys, imgs)}
        cond = m.encode(images, low)
        x = noise[0]
        tt = torch.zeros_like(x[:, 0, 0], dtype=torch.long)          # (B,): the batch stays dynamic
        if self.sampler == "consistency":
            x0 = x
            for k, t in enumerate(self.times):
                if k > 0:
                    a = float(m.alpha_bar(t))
                    x = a ** 0.5 * x0 + (1 - a) ** 0.5 * noise[k]
                x0 = consistency_fn(m, x, tt + t, cond, self.sigma_data).clamp(-1.0, 1.0)
            x = x0
        elif self.sampler in DDPM:
            clip = self.model.cfg.diffusion.clip_sample
            draw = 1
            for t, t_prev in zip(self.times, self.prev):
                x0 = m.to_x0(m.unet(x, tt + t, cond), x, tt + t)
                x0 = x0.clamp(-1.0, 1.0) if clip else x0
                c_x0, c_x, std = self._ddpm_coefficients(t, t_prev)
                x = c_x0 * x0 + c_x * x
                if t > 0:
                    x = x + std * noise[draw]
                    draw += 1
        else:
            for t, t_prev in zip(self.times, self.prev):
                x = m.ddim_step(m.unet(x, tt + t, cond), t, t_prev, x)
        return (x - self.act_offset) / self.act_scale


def _draw_noise(policy_like, batch: int, draws: int, generators) -> np.ndarray:
    """(draws, B, T, A) noise in the order the eager sampler draws it from ``generators``."""
    shape = (policy_like.horizon, policy_like.action_dim)
    if generators is None:
        return np.random.default_rng().standard_normal((draws, batch, *shape)).astype(np.float32)
    rows = [torch.stack([torch.randn(shape, generator=g) for g in generators]) for _ in range(draws)]
    return torch.stack(rows).numpy()


def _inputs(cfg, image_keys, obs: dict) -> list[np.ndarray]:
    """The graph's observation inputs from a (B, To, ...) observation batch."""
    missing = [k for k in cfg.obs_keys if k not in obs]
    if missing:
        raise DpkitError(f"observation lacks '{missing[0]}' (policy inputs: {', '.join(cfg.obs_keys)})")
    low = [lowdim_feature(k, obs[k], cfg.cube_yaw_features) for k in cfg.lowdim_keys]
    b, to = np.asarray(obs[cfg.obs_keys[0]]).shape[:2]
    lowdim = np.concatenate(low, axis=-1).astype(np.float32) if low else np.zeros((b, to, 0), np.float32)
    return [lowdim] + [np.ascontiguousarray(np.asarray(obs[k], dtype=np.uint8)) for k in image_keys]


def export_onnx(checkpoint: str | Path, steps: int, out: str | Path, sampler: str = "",
                batch: int = 2, check: bool = True) -> dict:
    """Export ``checkpoint`` at ``steps`` (0: its default) into the policy directory ``out`` (written
    atomically); returns the export's facts, with the parity against eager on ``batch``
    seeded rows when ``check``."""
    _need("onnx")
    if int(steps) < 0:
        raise DpkitError("--steps must be at least 1 (0: the policy's default)")
    policy = load_diffusion_policy(checkpoint, sampler=sampler)
    steps = int(steps) or policy.default_steps
    graph = ChunkGraph(policy, steps).eval()
    obs = example_obs(policy, batch)
    args = [torch.from_numpy(a) for a in _inputs(policy.cfg, policy.image_keys, obs)]
    noise = torch.from_numpy(_draw_noise(policy, batch, graph.draws, None))
    names = ["lowdim"] + [f"image.{k}" for k in policy.image_keys] + ["noise"]
    axes = {"lowdim": {0: "batch"}, "noise": {1: "batch"}, "actions": {0: "batch"},
            **{f"image.{k}": {0: "batch"} for k in policy.image_keys}}
    t0 = time.perf_counter()
    buf = io.BytesIO()
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")           # the tracer's notes on shape arithmetic
        torch.onnx.export(graph, (*args, noise), buf, input_names=names, output_names=["actions"],
                          dynamic_axes=axes, opset_version=OPSET, dynamo=False)
    facts = {"format": "onnx", "steps": int(steps), "sampler": graph.sampler, "noise_draws": graph.draws,
             "inputs": names, "opset": OPSET, "export_seconds": time.perf_counter() - t0,
             "source": str(resolve(checkpoint))}
    meta = {**policy.meta, "kind": "onnx", "export": facts, "policy_config": to_dict(policy.cfg),
            "action_dim": policy.action_dim, "normalizer": policy.normalizer.stats}
    meta.pop("weights_crc32", None)
    if check:
        facts["parity"] = parity(policy, OnnxPolicy(buf.getvalue(), meta), batch=batch)
        if not facts["parity"]["max_abs_diff"] <= PARITY_TOL:
            raise DpkitError(f"the exported graph differs from the eager policy by "
                             f"{facts['parity']['max_abs_diff']:.2e} (more than {PARITY_TOL:g}); nothing written")
    write_dir_atomically(Path(out), {GRAPH: buf.getvalue(), META: meta})
    return facts


def _image_size(meta: dict) -> int:
    env = meta.get("env_config") or {}
    size = env.get("image_size") or (env.get("gym") or {}).get("image_size") or 96
    return int(size[0] if isinstance(size, (list, tuple)) else size)


def example_obs(policy, batch: int, seed: int = 0) -> dict[str, np.ndarray]:
    """A (batch, To, ...) observation batch of the right shapes, values in the normaliser's
    range (the parity check's input)."""
    rng = np.random.default_rng(seed)
    cfg, stats = policy.cfg, policy.normalizer.stats
    out = {}
    for k in cfg.lowdim_keys:
        lo, hi = np.asarray(stats[k]["min"], np.float32), np.asarray(stats[k]["max"], np.float32)
        yaw = cfg.cube_yaw_features and k == "cube_pose" and lo.size == 4
        x = rng.uniform(0, 1, (batch, cfg.n_obs_steps, 3 if yaw else lo.size)).astype(np.float32)
        if yaw:                                    # x, y in range, the yaw folded into [-pi/4, pi/4)
            x[..., :2] = lo[:2] + x[..., :2] * (hi[:2] - lo[:2])
            x[..., 2] = (x[..., 2] - 0.5) * (np.pi / 2)
        else:
            x = lo + x * (hi - lo)
        out[k] = x
    size = _image_size(policy.meta)
    for k in cfg.image_keys:
        out[k] = rng.integers(0, 256, (batch, cfg.n_obs_steps, size, size, 3), dtype=np.uint8)
    return out


def parity(eager: DiffusionPolicy, exported: "OnnxPolicy", batch: int = 2, seed: int = 0) -> dict:
    """max |action difference| of the two on the same observations and seeded noise."""
    obs = example_obs(eager, batch, seed)
    gens = lambda: [torch.Generator().manual_seed(seed + i) for i in range(batch)]   # noqa: E731
    a = eager.predict_chunk(obs, steps=exported.default_steps, generators=gens())
    b = exported.predict_chunk(obs, generators=gens())
    return {"max_abs_diff": float(np.abs(a - b).max()), "batch": batch}


class OnnxPolicy(Policy):
    """An exported chunk graph behind the policy interface (ONNX Runtime, CPU provider
    unless ``providers`` names others, e.g. ``["CUDAExecutionProvider"]``)."""

    supports_guidance = False

    def __init__(self, graph: Path | bytes, meta: dict, providers: list[str] | None = None, threads: int = 0):
        ort = _need("onnxruntime")
        from dpkit.policy.config import PolicyConfig
        self.meta = meta
        self.cfg = from_dict(PolicyConfig, meta["policy_config"])
        self.normalizer = Normalizer(meta["normalizer"])
        ex = meta["export"]
        self.n_obs_steps, self.horizon = self.cfg.n_obs_steps, self.cfg.horizon
        self.n_action_steps = self.cfg.n_action_steps
        self.action_dim = int(meta["action_dim"])
        self.obs_keys, self.image_keys = self.cfg.obs_keys, self.cfg.image_keys
        self.default_steps = int(ex["steps"])
        self.draws = int(ex["noise_draws"])
        self.sampler = f"onnx:{ex['sampler']}"
        opts = ort.SessionOptions()
        if threads:
            opts.intra_op_num_threads = int(threads)
        avail = ort.get_available_providers()
        use = [p for p in (providers or ["CPUExecutionProvider"]) if p in avail] or ["CPUExecutionProvider"]
        src = graph if isinstance(graph, bytes) else str(Path(graph) / GRAPH)
        self._src, self._opts = src, opts
        self.session = ort.InferenceSession(src, opts, providers=use)
        self.names = [i.name for i in self.session.get_inputs()]
        self.last_info: dict = {}
        self.reset()

    def to(self, device) -> "OnnxPolicy":
        """``cuda[:N]``: ONNX Runtime's CUDA provider (the ``onnxruntime-gpu`` build), the CPU
        provider behind it for what it lacks; ``cpu``: as loaded."""
        import onnxruntime as ort
        dev = torch.device(device)
        if dev.type == "cpu":
            return self
        if dev.type != "cuda":
            raise DpkitError(f"an exported policy runs on the CPU or a CUDA GPU (ONNX Runtime), not on {device}")
        if "CUDAExecutionProvider" not in ort.get_available_providers():
            raise DpkitError(f"this onnxruntime {ort.__version__} has no CUDA provider (pip install onnxruntime-gpu)")
        self.session = ort.InferenceSession(self._src, self._opts, providers=[
            ("CUDAExecutionProvider", {"device_id": dev.index or 0}), "CPUExecutionProvider"])
        return self

    def nfe(self, steps: int | None = None) -> int:
        return self.default_steps

    def predict_chunk(self, obs_batch, steps=None, generators=None, sampler: str | None = None,
                      guide: dict | None = None) -> np.ndarray:
        if steps is not None and int(steps) != self.default_steps:
            raise DpkitError(f"this exported policy samples at K = {self.default_steps} only (asked for {steps}); "
                             f"export it again with --steps {steps}")
        if sampler:
            raise DpkitError("an exported policy's sampler is fixed at export; export it again with --sampler")
        arrays = _inputs(self.cfg, self.image_keys, obs_batch)
        noise = _draw_noise(self, arrays[0].shape[0], self.draws, generators)
        out = self.session.run(["actions"], dict(zip(self.names, [*arrays, noise])))[0]
        self.last_info = {"steps": self.default_steps, "nfe": self.default_steps}
        return out

    @property
    def parameters(self) -> int:
        return int(self.meta.get("parameters", 0))


def load_onnx_policy(path: str | Path, meta: dict | None = None, providers: list[str] | None = None,
                     threads: int = 0) -> OnnxPolicy:
    """The exported policy at ``path``; ``threads``: ONNX Runtime's intra-op threads (0: its default)."""
    p = resolve(path)
    meta = json.loads((p / META).read_text()) if meta is None else meta
    if not (p / GRAPH).is_file():
        raise DpkitError(f"exported policy {p} lacks {GRAPH}")
    if not isinstance(meta.get("export"), dict) or "steps" not in meta["export"]:
        raise DpkitError(f"exported policy {p}: policy.json lacks its 'export' facts")
    return OnnxPolicy(p, meta, providers, threads)
