"""Configuration of the diffusion policy: inputs, network sizes, diffusion (docs/policy.md)."""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

from dpkit.config import DpkitError
from dpkit.envs.config import IMAGE_KEYS
from dpkit.policy.samplers import sampler_names

PREDICTION_TYPES = ("epsilon", "sample", "v_prediction")


@dataclass
class EncoderConfig:
    """ResNet-18-topology CNN with GroupNorm and a spatial-softmax head."""

    widths: tuple[int, int, int, int] = (64, 128, 256, 512)
    blocks: tuple[int, int, int, int] = (2, 2, 2, 2)
    stem_pool: bool = True           # the 3x3 max-pool after the 7x7 stem
    keypoints: int = 32              # spatial-softmax keypoints
    feature_dim: int = 64            # per camera, per observation step
    crop: int = 84                   # random crop in training, centre crop in evaluation
    shared: bool = False             # one encoder for all cameras
    group_size: int = 16             # channels per GroupNorm group


@dataclass
class UNetConfig:
    """Conditional 1-D temporal U-Net (Chi et al. 2023)."""

    down_dims: tuple[int, ...] = (256, 512, 1024)
    kernel_size: int = 5
    n_groups: int = 8
    step_embed_dim: int = 128
    final_tanh: bool = False         # bound the output, for sample prediction (docs/design.md, distillation)


@dataclass
class DiffusionConfig:
    num_train_timesteps: int = 100
    beta_schedule: str = "squaredcos_cap_v2"
    clip_sample: bool = True
    # the network predicts the clean chunk x0: measured over 3 training seeds against epsilon
    # (docs/policy.md, "Defaults")
    prediction_type: str = "sample"
    # How the policy samples when a call does not say: a name of dpkit.policy.samplers and
    # the number of steps K. Distillation writes its student's here (and nowhere else).
    sampler: str = "ddim"
    inference_steps: int = 10
    sigma_data: float = 0.5          # the consistency sampler's data scale (Song et al. 2023)


@dataclass
class PolicyConfig:
    """A diffusion policy. ``obs`` names the observation groups: ``state`` adds the
    cube pose to the low-dimensional input; image groups add one camera each. The EE
    position is always an input.

    Any other store (docs/store-schema.md) names its inputs directly: ``lowdim_inputs``
    and ``image_inputs`` are store keys, filled by :func:`resolve_inputs` from the
    store's declared ``observation_keys``; when either is set, ``obs`` is not used."""

    preset: str = "tiny"
    obs: tuple[str, ...] = ("state",)
    n_obs_steps: int = 2
    horizon: int = 16
    n_action_steps: int = 8
    action_key: str = "action"
    cube_yaw_features: bool = True   # cube yaw as (sin 4 yaw, cos 4 yaw): continuous at 45 degrees
    lowdim_inputs: tuple[str, ...] = ()   # store keys of the low-dim input (any store); () = push-cube obs
    image_inputs: tuple[str, ...] = ()    # store keys of image inputs (any store)
    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    unet: UNetConfig = field(default_factory=UNetConfig)
    diffusion: DiffusionConfig = field(default_factory=DiffusionConfig)

    def validate(self) -> None:
        if self.generic:
            if not self.lowdim_inputs:
                raise DpkitError("the policy needs at least one low-dimensional input (policy.lowdim_inputs)")
        else:
            for o in self.obs:
                if o not in ("state",) + IMAGE_KEYS:
                    raise DpkitError(f"unknown observation group '{o}' (known: state, {', '.join(IMAGE_KEYS)}; "
                                     f"other stores declare their keys, docs/store-schema.md)")
        if not self.obs and not self.generic:
            raise DpkitError("the policy needs at least one observation group")
        if self.diffusion.prediction_type not in PREDICTION_TYPES:
            raise DpkitError(f"unknown prediction type '{self.diffusion.prediction_type}' "
                             f"(known: {', '.join(PREDICTION_TYPES)})")
        if self.diffusion.sampler not in sampler_names():
            raise DpkitError(f"unknown sampler '{self.diffusion.sampler}' (known: {', '.join(sampler_names())})")
        if self.diffusion.inference_steps < 1:
            raise DpkitError("diffusion.inference_steps must be positive")
        enc, unet = self.encoder, self.unet
        sizes = {"n_obs_steps": self.n_obs_steps, "horizon": self.horizon,
                 "diffusion.num_train_timesteps": self.diffusion.num_train_timesteps,
                 "encoder.keypoints": enc.keypoints, "encoder.feature_dim": enc.feature_dim,
                 "encoder.crop": enc.crop, "encoder.group_size": enc.group_size,
                 "encoder.widths": min(enc.widths), "encoder.blocks": min(enc.blocks),
                 "unet.down_dims": min(unet.down_dims, default=0), "unet.kernel_size": unet.kernel_size,
                 "unet.n_groups": unet.n_groups, "unet.step_embed_dim": unet.step_embed_dim}
        for name, value in sizes.items():
            if value < 1:
                raise DpkitError(f"policy.{name} must be positive, got {value}")
        if not self.diffusion.sigma_data > 0:
            raise DpkitError(f"policy.diffusion.sigma_data must be positive, got {self.diffusion.sigma_data}")
        if not 1 <= self.n_action_steps <= self.horizon - self.n_obs_steps + 1:
            raise DpkitError("n_action_steps must fit in the horizon after the observation steps")
        if self.horizon % (2 ** (len(self.unet.down_dims) - 1)):
            raise DpkitError("horizon must be divisible by 2^(levels-1) of the U-Net")

    @property
    def generic(self) -> bool:
        """Whether the inputs are named store keys rather than push-cube groups."""
        return bool(self.lowdim_inputs or self.image_inputs)

    @property
    def image_keys(self) -> tuple[str, ...]:
        if self.generic:
            return tuple(self.image_inputs)
        return tuple(k for k in IMAGE_KEYS if k in self.obs)

    @property
    def lowdim_keys(self) -> tuple[str, ...]:
        if self.generic:
            return tuple(self.lowdim_inputs)
        return ("ee_pos", "cube_pose") if "state" in self.obs else ("ee_pos",)

    @property
    def obs_keys(self) -> tuple[str, ...]:
        return self.lowdim_keys + self.image_keys


def with_store_inputs(cfg: PolicyConfig, attrs: dict) -> PolicyConfig:
    """A copy of ``cfg`` with its inputs filled from a store's declared keys (``observation_keys`` and
    ``action_key`` attributes, docs/store-schema.md). ``obs`` then picks among them:
    ``state`` takes every declared low-dim key, any other entry names a declared
    image key. Inputs given explicitly, and stores that declare nothing (push-cube
    recordings), are left as they are. ``cfg`` itself is not changed."""
    cfg = copy.deepcopy(cfg)
    declared = attrs.get("observation_keys")
    if not isinstance(declared, dict):
        return cfg
    if attrs.get("action_key") and cfg.action_key == "action":
        cfg.action_key = str(attrs["action_key"])
    if cfg.generic:
        return cfg
    lowdim = [str(k) for k in declared.get("lowdim", [])]
    images = [str(k) for k in declared.get("image", [])]
    unknown = [o for o in cfg.obs if o != "state" and o not in images]
    if unknown:
        raise DpkitError(f"observation '{unknown[0]}' is not declared by the store (use 'state' for its "
                         f"low-dim keys {', '.join(lowdim) or '(none)'}; "
                         f"its image keys: {', '.join(images) or '(none)'})")
    cfg.lowdim_inputs = tuple(lowdim) if "state" in cfg.obs else ()
    cfg.image_inputs = tuple(o for o in cfg.obs if o != "state")
    if not cfg.lowdim_inputs:
        raise DpkitError("the policy needs the store's low-dim keys: add 'state' to --obs "
                         f"(declared: {', '.join(lowdim) or '(none)'})")
    return cfg


def preset(name: str) -> dict:
    """The values of a preset, as a training-config mapping (``policy`` sizes and
    ``train`` loop values), to lie below the user's own.

    ``tiny`` was sized by measurement to train on 2 CPU cores in minutes. Its learning
    rate: 5e-4 gave an open-loop action error after 3000 steps of 0.107 of the data's
    spread, Chi et al.'s 1e-4 0.262; 1e-3 beat 5e-4 in closed loop on each of 3
    training seeds (52.5 vs 47.7 %, paired p = 0.048; docs/policy.md, "Defaults").
    ``chi2023`` is the full size of Chi et al. (2023).
    """
    if name == "tiny":
        return {"policy": {"preset": "tiny",
                           "encoder": {"widths": [16, 32, 64, 128], "keypoints": 16, "feature_dim": 32,
                                       "crop": 84, "stem_pool": True},
                           "unet": {"down_dims": [32, 64, 128], "kernel_size": 5, "n_groups": 8,
                                    "step_embed_dim": 64}},
                "train": {"lr": 1e-3}}
    if name == "chi2023":
        return {"policy": {"preset": "chi2023",
                           "encoder": {"widths": [64, 128, 256, 512], "keypoints": 32, "feature_dim": 64,
                                       "crop": 84},
                           "unet": {"down_dims": [256, 512, 1024], "kernel_size": 5, "n_groups": 8,
                                    "step_embed_dim": 128}},
                "train": {}}
    raise DpkitError(f"unknown preset '{name}' (known: {', '.join(PRESETS)})")


PRESETS = ("tiny", "chi2023")
