"""Data quality of demonstration stores: four scores, their figure and filtering.

``config`` (what each score reads and its parameters), ``paths`` (episodes as 2-D
paths, the task's regions), ``scores`` (the scores and their definitions), ``plot``
(the four-panel figure), ``filtering`` (a new store without the worst episodes) and
``commands`` (what ``dpkit score`` and ``dpkit filter`` do). See docs/data-quality.md.
"""

from dpkit.data.quality.commands import (FilterConfig, ScoreConfig, filter_command, score_stores,
                                         store_names)
from dpkit.data.quality.config import (PATHS, SCORES, CoverageConfig, DiversityConfig, ErrorHandlingConfig,
                                       QualityConfig, RegionConfig, SmoothnessConfig)
from dpkit.data.quality.filtering import filter_store, inside_box, parse_drop, starts_in_box, worst
from dpkit.data.quality.paths import Paths, Regions, load_paths, resolve_regions
from dpkit.data.quality.plot import plot_quality
from dpkit.data.quality.scores import (QualityResult, belt_masks, coverage, coverage_grid, diversity,
                                       error_handling, mean_distance_in_rectangle, pairwise_distances,
                                       resample, score_paths, score_store, smoothness)

__all__ = [
    "PATHS", "SCORES", "CoverageConfig", "DiversityConfig", "ErrorHandlingConfig", "QualityConfig",
    "RegionConfig", "SmoothnessConfig",
    "Paths", "Regions", "load_paths", "resolve_regions",
    "QualityResult", "belt_masks", "coverage", "coverage_grid", "diversity", "error_handling",
    "mean_distance_in_rectangle", "pairwise_distances", "resample", "score_paths", "score_store",
    "smoothness",
    "plot_quality",
    "filter_store", "inside_box", "parse_drop", "starts_in_box", "worst",
    "FilterConfig", "ScoreConfig", "filter_command", "score_stores", "store_names",
]
