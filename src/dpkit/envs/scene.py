"""Scene contents and cameras: table, cube, target marker, RGB and segmentation images."""

from __future__ import annotations

import numpy as np
from dpkit.envs._bullet import p

from dpkit.envs.config import PushCubeConfig

ROBOT_SEG_COLOR = (235, 235, 235)
BACKGROUND_SEG_COLOR = (0, 0, 0)
# The overview camera of episode videos (dpkit.eval.video): the whole arm, every cube start
# (x 0.28-0.40, y +-0.35) and the target, seen from the front right. Fixed: a varied
# ``camera_eye`` moves the policy's camera, never this one.
VIDEO_EYE, VIDEO_TARGET, VIDEO_FOV = (1.0, -0.55, 0.95), (0.25, 0.0, 0.3), 60.0


def _rgba(rgb, alpha: float = 1.0) -> list[float]:
    return [float(rgb[0]), float(rgb[1]), float(rgb[2]), alpha]


def build_scene(c, cfg: PushCubeConfig) -> dict[str, int]:
    """Create table, cube and target marker; return their body ids."""
    plane = c.loadURDF("plane.urdf", [0, 0, 0])
    c.changeVisualShape(plane, -1, rgbaColor=_rgba(cfg.table_color), textureUniqueId=-1)
    c.changeDynamics(plane, -1, lateralFriction=cfg.table_friction)
    half = cfg.cube_size / 2
    col = c.createCollisionShape(p.GEOM_BOX, halfExtents=[half] * 3)
    vis = c.createVisualShape(p.GEOM_BOX, halfExtents=[half] * 3, rgbaColor=_rgba(cfg.cube_color))
    cube = c.createMultiBody(cfg.cube_mass, col, vis, [0.35, 0.0, half])
    c.changeDynamics(cube, -1, lateralFriction=cfg.cube_friction, spinningFriction=0.001,
                     rollingFriction=0.0)
    # Visual-only marker: no collision shape, radius = success radius.
    mark = c.createVisualShape(p.GEOM_CYLINDER, radius=cfg.success_radius, length=0.001,
                               rgbaColor=_rgba(cfg.target_color))
    target = c.createMultiBody(0, -1, mark, [cfg.target[0], cfg.target[1], 0.0006])
    bodies = {"table": plane, "cube": cube, "target": target}
    if cfg.distractor:          # visual only, like the marker: it can mislead a camera, never block a push
        size = cfg.distractor_size
        shape = c.createVisualShape(p.GEOM_CYLINDER, radius=size / 2, length=size,
                                    rgbaColor=_rgba(cfg.distractor_color))
        x, y = cfg.distractor_xy
        bodies["distractor"] = c.createMultiBody(0, -1, shape, [x, y, size / 2])
    return bodies


def light_args(cfg: PushCubeConfig) -> dict:
    """getCameraImage's light arguments; none for the default light, so the default
    task renders exactly as it did before lights were configurable."""
    args = {}
    if cfg.light_direction is not None:
        args["lightDirection"] = [float(v) for v in cfg.light_direction]
    if cfg.light_intensity != 1.0:
        i = float(cfg.light_intensity)
        args.update(lightAmbientCoeff=0.6 * i, lightDiffuseCoeff=0.35 * i, lightSpecularCoeff=0.05 * i)
    return args


class Cameras:
    """The fixed scene camera and the optional wrist camera (TinyRenderer, CPU)."""

    def __init__(self, c, cfg: PushCubeConfig, bodies: dict[str, int], robot_uid: int):
        self.c = c
        self.cfg = cfg
        self.view = c.computeViewMatrix(list(cfg.camera_eye), list(cfg.camera_target), [0, 0, 1])
        self.proj = c.computeProjectionMatrixFOV(cfg.camera_fov, 1.0, 0.05, 4.0)
        self.wrist_proj = c.computeProjectionMatrixFOV(75.0, 1.0, 0.01, 2.0)
        # Segmentation colours keep each object's primary colour (docs/design.md): the episode's
        # own colours, or with seg_colors="class" the default task's, whatever was drawn.
        lut = {-1: BACKGROUND_SEG_COLOR, robot_uid: ROBOT_SEG_COLOR}
        src = PushCubeConfig() if cfg.seg_colors == "class" else cfg
        for name, color in (("table", src.table_color), ("cube", src.cube_color),
                            ("target", src.target_color), ("distractor", src.distractor_color)):
            if name in bodies:
                lut[bodies[name]] = tuple(int(round(255 * v)) for v in color)
        size = max(lut) + 2
        self._light = light_args(cfg)
        self._seg_lut = np.zeros((size, 3), dtype=np.uint8)
        for uid, color in lut.items():
            self._seg_lut[uid + 1] = color

    def _shoot(self, size: int, view, proj, want_seg: bool):
        flags = 0 if want_seg else p.ER_NO_SEGMENTATION_MASK
        _, _, rgba, _, seg = self.c.getCameraImage(size, size, view, proj, renderer=p.ER_TINY_RENDERER,
                                                   flags=flags, **self._light)
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(size, size, 4)[..., :3]
        segimg = None
        if want_seg:
            ids = np.asarray(seg, dtype=np.int64).reshape(size, size)
            ids = np.clip(ids, -1, len(self._seg_lut) - 2)
            segimg = self._seg_lut[ids + 1]
        return rgb, segimg

    def scene(self, want_rgb: bool, want_seg: bool, size: int | None = None) -> dict[str, np.ndarray]:
        """One render of the fixed camera gives both the RGB and the segmentation image."""
        size = size or self.cfg.image_size
        rgb, seg = self._shoot(size, self.view, self.proj, want_seg)
        out = {}
        if want_rgb:
            out["rgb"] = rgb
        if want_seg:
            out["seg"] = seg
        return out

    def video(self, size: int = 256) -> np.ndarray:
        """The overview camera of episode videos (``VIDEO_EYE``), RGB, ``size`` x ``size``."""
        view = self.c.computeViewMatrix(list(VIDEO_EYE), list(VIDEO_TARGET), [0, 0, 1])
        proj = self.c.computeProjectionMatrixFOV(VIDEO_FOV, 1.0, 0.05, 4.0)
        rgb, _ = self._shoot(size, view, proj, False)
        return rgb

    def wrist(self, hand_pos, hand_orn) -> np.ndarray:
        rot = np.asarray(self.c.getMatrixFromQuaternion(hand_orn)).reshape(3, 3)
        forward, up = rot[:, 2], -rot[:, 0]
        eye = np.asarray(hand_pos) - 0.10 * forward + 0.05 * up
        view = self.c.computeViewMatrix(list(eye), list(eye + forward * 0.3 - 0.05 * up), list(up))
        rgb, _ = self._shoot(self.cfg.image_size, view, self.wrist_proj, False)
        return rgb
