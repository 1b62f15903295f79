"""Configuration of the data-quality scores (what each score reads and its parameters).

The scores themselves and their definitions are in :mod:`dpkit.data.quality.scores`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from dpkit.config import DpkitError

SCORES = ("smoothness", "coverage", "diversity", "error_handling")
PATHS = {"ee": "ee_pos", "ee_target": "ee_target", "cube": "cube_pose"}


# ---------------------------------------------------------------- configuration
def _check_path(path: str, where: str) -> None:
    if path not in PATHS:
        raise DpkitError(f"{where}.path: '{path}' is not one of {', '.join(PATHS)}")


@dataclass
class RegionConfig:
    """Start rectangle and target; ``None`` takes the store's env_config value."""

    start_x: tuple[float, float] | None = None
    start_y: tuple[float, float] | None = None
    target: tuple[float, float] | None = None
    success_radius: float | None = None
    belt_width: float = 0.05          # one cube edge

    def validate(self) -> None:
        for name in ("start_x", "start_y"):
            value = getattr(self, name)
            if value is not None and value[0] > value[1]:
                raise DpkitError(f"regions.{name}: low {value[0]} above high {value[1]}")
        if self.success_radius is not None and self.success_radius < 0:
            raise DpkitError("regions.success_radius must not be negative")
        if self.belt_width < 0:
            raise DpkitError("regions.belt_width must not be negative")


@dataclass
class SmoothnessConfig:
    path: str = "ee"
    min_step: float = 0.0005          # m; shorter steps are pauses (evenness only)
    turn_penalty: float = 0.1         # λ in P = exp(-λ Σ c_k)
    turn_angle_deg: float = 120.0     # turns sharper than this are counted as turn-backs

    def validate(self) -> None:
        _check_path(self.path, "smoothness")
        if self.min_step < 0 or self.turn_penalty < 0:
            raise DpkitError("smoothness.min_step and smoothness.turn_penalty must not be negative")
        if not 0 < self.turn_angle_deg <= 180:
            raise DpkitError("smoothness.turn_angle_deg must be in (0, 180]")


@dataclass
class CoverageConfig:
    path: str = "cube"
    grid_spacing: float = 0.02        # m between grid points
    kernel_sigma: float = 0.02        # m, Gaussian kernel
    saturation: float = 5.0           # points of kernel weight for 63 % coverage

    def validate(self) -> None:
        _check_path(self.path, "coverage")
        if self.grid_spacing <= 0 or self.kernel_sigma <= 0 or self.saturation <= 0:
            raise DpkitError("coverage.grid_spacing, kernel_sigma and saturation must be positive")


@dataclass
class DiversityConfig:
    path: str = "cube"
    points: int = 32                  # resampled points per path
    reference: float | None = None    # m; None: mean distance in the start rectangle

    def validate(self) -> None:
        _check_path(self.path, "diversity")
        if self.points < 2:
            raise DpkitError("diversity.points must be at least 2")
        if self.reference is not None and self.reference <= 0:
            raise DpkitError("diversity.reference must be positive")


@dataclass
class ErrorHandlingConfig:
    path: str = "cube"

    def validate(self) -> None:
        _check_path(self.path, "error_handling")


@dataclass
class QualityConfig:
    """Parameters of the four data-quality scores (see :mod:`dpkit.data.quality.scores`)."""

    regions: RegionConfig = field(default_factory=RegionConfig)
    smoothness: SmoothnessConfig = field(default_factory=SmoothnessConfig)
    coverage: CoverageConfig = field(default_factory=CoverageConfig)
    diversity: DiversityConfig = field(default_factory=DiversityConfig)
    error_handling: ErrorHandlingConfig = field(default_factory=ErrorHandlingConfig)

    def validate(self) -> None:
        for part in (self.regions, self.smoothness, self.coverage, self.diversity, self.error_handling):
            part.validate()

    def paths(self) -> list[str]:
        return sorted({self.smoothness.path, self.coverage.path, self.diversity.path,
                       self.error_handling.path})
