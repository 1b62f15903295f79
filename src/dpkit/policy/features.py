"""Low-dimensional input features of the policy.

The cube's yaw is stored folded into [-pi/4, pi/4) (its 90-degree symmetry), which
jumps from +pi/4 to -pi/4 when the cube turns through 45 degrees. The policy sees
(sin 4 yaw, cos 4 yaw) instead: continuous, and the same for symmetric poses.
"""

from __future__ import annotations

import numpy as np


def lowdim_feature(key: str, x: np.ndarray, yaw_features: bool = True) -> np.ndarray:
    x = np.asarray(x, dtype=np.float32)
    if yaw_features and key == "cube_pose" and x.shape[-1] == 3:
        yaw = 4.0 * x[..., 2:3]
        return np.concatenate([x[..., :2], np.sin(yaw), np.cos(yaw)], axis=-1).astype(np.float32)
    return x
