"""Configuration of the push-cube task (docs/design.md, the task)."""

from __future__ import annotations

from dataclasses import dataclass

from dpkit.config import DpkitError
from dpkit.envs.vary import parse as parse_vary

IMAGE_KEYS = ("rgb", "seg", "wrist")          # the push-cube cameras: the one list dpkit keeps of them
OBS_MODES = ("state",) + IMAGE_KEYS
ACTION_MODES = ("ee_abs", "ee_rel", "joints")
LATENCY_MODES = ("none", "measured", "fixed", "profile")
SEG_COLORS = ("object", "class")


@dataclass
class PushCubeConfig:
    """The push-cube task. Defaults reproduce the seed's standard task.

    Lengths in metres, times in seconds, angles in radians. The low-dimensional
    observations (``ee_pos``, ``cube_pose``, ``joints``) are always returned; ``obs``
    chooses which camera images are rendered in addition.
    """

    obs: tuple[str, ...] = ("state",)
    # relative EE deltas: learned better than absolute targets, measured over 3 training seeds
    # (docs/policy.md, "Defaults"); the absolute target is recorded beside them as 'ee_target'
    action_mode: str = "ee_rel"
    control_hz: float = 20.0
    physics_hz: float = 240.0
    max_steps: int = 240
    # Time-critical variant: a limit on simulated time; policy latency charged to it.
    time_limit_s: float | None = None
    latency: str = "none"
    fixed_latency_s: float = 0.0
    latency_profile: str = "rtx3080-seed"   # latency "profile": a + b * NFE per call (dpkit.eval.latency)
    # Scene.
    start_x: tuple[float, float] = (0.28, 0.40)
    start_y: tuple[float, float] = (-0.35, 0.35)
    target: tuple[float, float] = (0.60, 0.0)
    success_radius: float = 0.02
    cube_size: float = 0.05
    cube_mass: float = 0.2
    cube_friction: float = 0.5
    table_friction: float = 0.5
    cube_color: tuple[float, float, float] = (0.85, 0.1, 0.1)
    table_color: tuple[float, float, float] = (0.55, 0.45, 0.35)
    target_color: tuple[float, float, float] = (0.1, 0.8, 0.1)
    # Robot.
    ee_height: float = 0.025
    ee_start: tuple[float, float] = (0.20, 0.0)
    workspace_x: tuple[float, float] = (0.15, 0.75)
    workspace_y: tuple[float, float] = (-0.45, 0.45)
    max_ee_step: float = 0.03
    # Cameras.
    image_size: int = 96
    render_size: int = 256
    camera_eye: tuple[float, float, float] = (1.05, 0.0, 0.75)
    camera_target: tuple[float, float, float] = (0.45, 0.0, 0.0)
    camera_fov: float = 55.0
    # Lighting of the TinyRenderer: None keeps pybullet's built-in light; the intensity
    # scales its ambient, diffuse and specular coefficients (0.6, 0.35, 0.05).
    light_direction: tuple[float, float, float] | None = None
    light_intensity: float = 1.0
    # A visual-only distractor (a cylinder: no collision, so physics is unchanged).
    distractor: bool = False
    distractor_xy: tuple[float, float] = (0.55, 0.30)
    distractor_size: float = 0.04
    distractor_color: tuple[float, float, float] = (0.15, 0.35, 0.9)
    # Segmentation colours: "object" draws each object in its own colour (docs/design.md, so a
    # varied cube colour is also the cube's segmentation colour); "class" draws each
    # object in its default-task colour whatever the episode's appearance, as a
    # segmentation model that labels object classes would (docs/generalisation.md).
    seg_colors: str = "object"
    # Per-episode variations drawn from the episode seed (dpkit.envs.vary, docs/generalisation.md).
    vary: tuple[str, ...] = ()

    def validate(self) -> None:
        for mode in self.obs:
            if mode not in OBS_MODES:
                raise DpkitError(f"unknown observation mode '{mode}' (known: {', '.join(OBS_MODES)})")
        if self.action_mode not in ACTION_MODES:
            raise DpkitError(
                f"unknown action mode '{self.action_mode}' (known: {', '.join(ACTION_MODES)})")
        if self.latency not in LATENCY_MODES:
            raise DpkitError(f"unknown latency mode '{self.latency}' (known: {', '.join(LATENCY_MODES)})")
        finite = 0 < self.control_hz < float("inf") and 0 < self.physics_hz < float("inf")
        ratio = self.physics_hz / self.control_hz if finite else 0.0
        if not finite or abs(ratio - round(ratio)) > 1e-9 or ratio < 1:
            raise DpkitError("physics_hz must be a positive multiple of control_hz")
        if self.max_steps < 1:
            raise DpkitError("max_steps must be at least 1")
        for name in ("image_size", "render_size"):
            if not 16 <= getattr(self, name) <= 4096:
                raise DpkitError(f"{name} must be in 16 .. 4096 pixels, got {getattr(self, name)}")
        if self.time_limit_s is not None and not self.time_limit_s > 0:
            raise DpkitError(f"time_limit_s must be positive (or null: no limit), got {self.time_limit_s}")
        if not (self.success_radius > 0 and self.max_ee_step > 0):
            raise DpkitError("success_radius and max_ee_step must be positive")
        for name in ("fixed_latency_s", "cube_friction", "table_friction", "ee_height"):
            if getattr(self, name) < 0:
                raise DpkitError(f"{name} must be 0 or more, got {getattr(self, name)}")
        if not 0 < self.camera_fov < 180:
            raise DpkitError(f"camera_fov must be in (0, 180) degrees, got {self.camera_fov}")
        if not (self.cube_size > 0 and self.cube_mass > 0 and self.light_intensity > 0
                and self.distractor_size > 0):
            raise DpkitError("cube_size, cube_mass, light_intensity and distractor_size must be positive")
        if self.light_direction is not None and not any(self.light_direction):
            raise DpkitError("light_direction must not be zero")
        if self.seg_colors not in SEG_COLORS:
            raise DpkitError(f"unknown seg_colors '{self.seg_colors}' (known: {', '.join(SEG_COLORS)})")
        parse_vary(self.vary)
        for name in ("start_x", "start_y", "workspace_x", "workspace_y"):
            lo, hi = getattr(self, name)
            if lo > hi:
                raise DpkitError(f"{name}: low {lo} above high {hi}")

    @property
    def substeps(self) -> int:
        return int(round(self.physics_hz / self.control_hz))

    @property
    def dt(self) -> float:
        return 1.0 / self.control_hz

    @property
    def image_keys(self) -> tuple[str, ...]:
        return tuple(k for k in IMAGE_KEYS if k in self.obs)

    @property
    def action_dim(self) -> int:
        return 7 if self.action_mode == "joints" else 2


def time_critical_config(**overrides) -> PushCubeConfig:
    """The time-critical variant of the task (docs/design.md): 5 s of simulated time,
    joint-angle actions, policy latency charged to the clock."""
    base = dict(time_limit_s=5.0, action_mode="joints", latency="measured")
    base.update(overrides)
    cfg = PushCubeConfig(**base)
    cfg.validate()
    return cfg
