"""DiffusionPolicy: the teacher (and the base of every distilled student)."""

from __future__ import annotations

import numpy as np
import torch

from dpkit.config import DpkitError, from_dict, to_dict
from dpkit.policy.base import MAX_SAMPLES, Policy, autocast, check_engine, check_precision
from dpkit.policy.checkpoint import nonfinite_key, read_meta, read_weights, resolve, save_policy, weights_crc
from dpkit.policy.config import PolicyConfig
from dpkit.policy.diffusion import DiffusionModel
from dpkit.policy.features import lowdim_feature
from dpkit.policy.guidance import Guide
from dpkit.policy.normalizer import Normalizer
from dpkit.policy.samplers import get_sampler


def _autocast_forward(forward, device, precision: str):
    """``forward`` under ``torch.autocast`` on ``device()`` at ``precision``, its tensor
    output cast back to float32."""
    def wrapped(*args, **kwargs):
        with autocast(device(), precision):
            out = forward(*args, **kwargs)
        return out.float() if torch.is_tensor(out) else out
    return wrapped


class DiffusionPolicy(Policy):
    """A trained diffusion model behind the common policy interface.

    How ``predict_chunk`` samples when the call does not say is the config's
    (``cfg.diffusion.sampler`` and ``.inference_steps``, see
    :mod:`dpkit.policy.samplers`); a distilled student is the same class with its own
    weights and config (a consistency student names the ``consistency`` sampler).
    """

    def __init__(self, cfg: PolicyConfig, model: DiffusionModel, normalizer: Normalizer, meta: dict | None = None):
        self.cfg = cfg
        self.model = model.eval()
        self.normalizer = normalizer
        self.meta = dict(meta or {})
        self.n_obs_steps = cfg.n_obs_steps
        self.horizon = cfg.horizon
        self.n_action_steps = cfg.n_action_steps
        self.action_dim = model.action_dim
        self.obs_keys = cfg.obs_keys
        self.image_keys = cfg.image_keys
        self.last_info: dict = {}
        self.device = torch.device("cpu")
        self.reset()

    def to(self, device) -> "DiffusionPolicy":
        """Run the network on ``device`` (``cpu``, ``cuda[:N]``, ``mps``; see
        :func:`dpkit.policy.base.resolve_device`); observations come in and actions go out
        as numpy arrays on the CPU, and the seeded noise is drawn on the CPU, so the same
        episode seeds give the same noise on every device."""
        self.device = torch.device(device)
        self.model.to(self.device)
        return self

    def set_engine(self, name: str) -> "DiffusionPolicy":
        """``compile``: the encoder and the U-Net through ``torch.compile`` (in place, so the
        weights keep their names; the first calls of each batch size compile, later ones
        run the compiled graph); ``eager``: as they are."""
        name = check_engine(name)
        if name == "compile" and self.engine != "compile":
            self.model.unet.compile(dynamic=True)
            self.model.encoder.compile(dynamic=True)
        elif name == "eager" and self.engine == "compile":
            raise DpkitError("a compiled policy cannot be made eager again: load it anew")
        self.engine = name
        return self

    def set_precision(self, name: str) -> "DiffusionPolicy":
        """The encoder's and the U-Net's forward passes under ``torch.autocast`` at bf16 or
        fp16, their outputs cast back to float32 (fp32: as they are): the weights, the
        sampler's arithmetic and its noise stay float32, whichever sampler runs."""
        self.precision = check_precision(name)
        for module in (self.model.encoder, self.model.unet):
            module.__dict__.pop("forward", None)             # the class's own forward again
            if self.precision != "fp32":
                module.forward = _autocast_forward(module.forward, lambda: self.device, self.precision)
        return self

    # ------------------------------------------------------------ tensors
    def prepare(self, obs: dict[str, np.ndarray | torch.Tensor]) -> tuple[dict[str, torch.Tensor], torch.Tensor]:
        """(B, To, ...) observations -> (normalised images, normalised low-dim (B, To, D))."""
        low = []
        for key in self.cfg.lowdim_keys:
            if key not in obs:
                raise DpkitError(f"observation lacks '{key}' (policy inputs: {', '.join(self.obs_keys)})")
            x = torch.from_numpy(lowdim_feature(key, obs[key], self.cfg.cube_yaw_features))
            low.append(self.normalizer.normalize(key, x.to(self.device)))
        images = {}
        for key in self.cfg.image_keys:
            if key not in obs:
                raise DpkitError(f"observation lacks image '{key}'")
            images[key] = Normalizer.images(torch.as_tensor(np.asarray(obs[key])).to(self.device))
        return images, torch.cat(low, dim=-1)

    @property
    def sampler(self) -> str:
        return self.cfg.diffusion.sampler

    @property
    def default_steps(self) -> int:
        return int(self.cfg.diffusion.inference_steps)

    def use_sampler(self, name: str) -> "DiffusionPolicy":
        """Sample with ``name`` from now on (one-line error on an unknown name)."""
        get_sampler(name)
        self.cfg.diffusion.sampler = name
        return self

    supports_guidance = True

    def set_samples(self, n: int) -> "DiffusionPolicy":
        """Sample ``n`` chunks per call from the row's own generator, one after another, and
        execute the medoid: the chunk whose executed actions (normalised) lie closest, summed
        over the others, to the rest. It keeps one real sample (a mean of two modes would be
        neither) and favours the mode most samples agree on; ``n`` = 1 is plain sampling."""
        n = int(n)
        if not 1 <= n <= MAX_SAMPLES:
            raise DpkitError(f"samples must be in 1..{MAX_SAMPLES}, got {n}")
        self.samples = n
        return self

    def _medoid(self, x: torch.Tensor, n: int) -> torch.Tensor:
        """(B n, T, A) chunks, ``n`` per row in order -> the (B, T, A) medoid of each row's,
        compared on the positions the robot executes (after the observation steps)."""
        chunks = x.reshape(-1, n, *x.shape[1:])
        start = self.n_obs_steps - 1
        window = chunks[:, :, start:start + max(1, int(self.n_action_steps))].flatten(2)
        score = torch.cdist(window, window).sum(-1)             # (B, n): summed distance to the others
        return chunks[torch.arange(chunks.shape[0], device=x.device), score.argmin(-1)]

    @torch.no_grad()
    def sample(self, cond: torch.Tensor, steps: int | None = None, generators=None,
               sampler: str | None = None, guide: Guide | None = None) -> torch.Tensor:
        """Normalised action chunks from encoded observations (the policy's sampler and
        steps unless given; ``guide``: real-time chunking targets, normalised)."""
        steps = int(steps or self.default_steps)
        return get_sampler(sampler or self.sampler).sample(self.model, cond, steps, generators, guide=guide)

    @torch.no_grad()
    def predict_chunk(self, obs_batch, steps=None, generators=None, sampler: str | None = None,
                      guide: dict | None = None) -> np.ndarray:
        """``guide``: ``{"targets": (B, T, A) actions (NaN where free), "weights": (B, T)}``
        (optional ``"finish"``: :class:`dpkit.policy.guidance.Guide`), the chunk steered
        toward them (real-time chunking, :mod:`dpkit.policy.guidance`)."""
        steps = int(steps or self.default_steps)
        images, lowdim = self.prepare(obs_batch)
        cond = self.model.encode(images, lowdim)
        n = int(self.samples)
        if n > 1:                        # n chunks per row, drawn in turn from the row's generator
            cond = cond.repeat_interleave(n, 0)
            generators = None if generators is None else [gen for gen in generators for _ in range(n)]
        g = None
        if guide is not None:
            targets = torch.as_tensor(np.asarray(guide["targets"], dtype=np.float32))
            weights = torch.as_tensor(np.asarray(guide["weights"], dtype=np.float32))
            targets = self.normalizer.normalize(self.cfg.action_key, torch.nan_to_num(targets))
            g = Guide(targets.repeat_interleave(n, 0), weights.repeat_interleave(n, 0),
                      finish=guide.get("finish", "none"))
        x = self.sample(cond, steps, generators, sampler, guide=g)
        if n > 1:
            x = self._medoid(x, n)
        actions = self.normalizer.unnormalize(self.cfg.action_key, x)
        self.last_info = {"steps": steps, "nfe": self.nfe(steps, sampler), **({"samples": n} if n > 1 else {})}
        return actions.cpu().numpy()

    def nfe(self, steps: int, sampler: str | None = None) -> int:
        """Network evaluations per chunk at ``steps``."""
        return get_sampler(sampler or self.sampler).nfe(int(steps))

    # ------------------------------------------------------------ facts
    @property
    def parameters(self) -> int:
        return sum(p.numel() for p in self.model.parameters())

    # ------------------------------------------------------------ persistence
    def save(self, path, extra_meta: dict | None = None):
        meta = {**self.meta, **(extra_meta or {})}
        meta.update({"kind": "diffusion", "policy_config": to_dict(self.cfg),
                     "lowdim_dim": self.model.encoder.lowdim_dim, "action_dim": self.action_dim,
                     "normalizer": self.normalizer.stats, "parameters": self.parameters})
        return save_policy(path, {k: v.detach().cpu() for k, v in self.model.state_dict().items()}, meta)

    @classmethod
    def build(cls, cfg: PolicyConfig, lowdim_dim: int, action_dim: int, normalizer: Normalizer,
              meta: dict | None = None) -> "DiffusionPolicy":
        return cls(cfg, DiffusionModel(cfg, lowdim_dim, action_dim), normalizer, meta)


def load_diffusion_policy(path, sampler: str = "", meta: dict | None = None) -> DiffusionPolicy:
    """A diffusion policy checkpoint (a teacher or any distilled student); ``sampler``
    replaces the one its config names; ``meta``: its JSON when the caller has read it
    already. Other kinds are loaded by :mod:`dpkit.factory`."""
    meta = read_meta(path) if meta is None else meta
    kind = meta.get("kind", "diffusion")
    if kind != "diffusion":
        raise DpkitError(f"checkpoint {resolve(path)} holds a '{kind}' policy, not a diffusion policy")
    where = f"checkpoint {resolve(path)}"
    for key, kind, what in (("policy_config", dict, "a mapping"), ("normalizer", dict, "a mapping"),
                            ("lowdim_dim", int, "a positive integer"), ("action_dim", int, "a positive integer")):
        value = meta.get(key)
        if not isinstance(value, kind) or isinstance(value, bool) or (kind is int and value < 1):
            raise DpkitError(f"{where}: policy.json " + (f"lacks '{key}'" if key not in meta else
                                                         f"'{key}' is not {what}: {value!r}"))
    try:
        cfg = from_dict(PolicyConfig, meta["policy_config"])
        normalizer = Normalizer(meta["normalizer"])
    except DpkitError as exc:
        raise DpkitError(f"{where}: policy.json: {exc}") from None
    model = DiffusionModel(cfg, meta["lowdim_dim"], meta["action_dim"])
    state = read_weights(path)
    expected = model.state_dict()
    for key, tensor in state.items():
        if key in expected and tuple(tensor.shape) != tuple(expected[key].shape):
            raise DpkitError(f"checkpoint {resolve(path)}: weights do not match its config "
                             f"('{key}' has shape {tuple(tensor.shape)}, the config makes "
                             f"{tuple(expected[key].shape)})")
    bad = nonfinite_key(state)
    if bad is not None:
        raise DpkitError(f"checkpoint {resolve(path)}: weights hold NaN or inf ('{bad}'); "
                         f"the run that wrote it diverged")
    missing, unexpected = model.load_state_dict(state, strict=False)
    if missing or unexpected:
        raise DpkitError(f"checkpoint {resolve(path)}: weights do not match its config "
                         f"(missing {len(missing)}, unexpected {len(unexpected)} tensors)")
    crc = meta.get("weights_crc32")         # checkpoints written before it was kept have none
    if crc is not None and weights_crc(state) != crc:
        raise DpkitError(f"checkpoint {resolve(path)}: policy.safetensors fails its checksum "
                         f"(corrupted weights, or not the ones its policy.json was written with)")
    policy = DiffusionPolicy(cfg, model, normalizer, meta)
    return policy.use_sampler(sampler) if sampler else policy
