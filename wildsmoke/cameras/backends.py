"""The cameras stage's choice of backend: DUSt3R's geometry, calibrated transforms, or the built-in SfM.

Pure numpy: the caller reads ``geometry.h5`` (:mod:`wildsmoke.io.geometry`) or the transforms
(:mod:`wildsmoke.io.transforms`) and writes the result.
"""

from __future__ import annotations

import numpy as np

from wildsmoke.cameras.dust3r import cameras_from_geometry
from wildsmoke.cameras.model import CameraConfig, Cameras
from wildsmoke.cameras.pointmaps import Geometry
from wildsmoke.cameras.sfm import builtin
from wildsmoke.cameras.transforms import from_transforms


def stage_cameras(
    backend: str,
    frames: np.ndarray,
    masks: np.ndarray,
    config: CameraConfig,
    geometry: Geometry | None = None,
    transforms: tuple[np.ndarray, float | np.ndarray, tuple[int, int]] | None = None,
    threads: int = 1,
) -> Cameras:
    """The cameras of a clip by ``backend``: "dust3r" | "transforms" | "builtin".

    frames (T,H,W,3) RGB in [0,1]; masks (T,H,W) soft in [0,1]. dust3r: ``geometry`` (the
    geometry stage's); transforms: ``transforms`` = (transform_matrix (T,4,4) or (4,4),
    camera_angle_x (rad), the calibrated image size (W,H) px); builtin: structure from motion
    on ``threads`` threads.
    """
    height, width = frames.shape[1:3]
    if backend == "dust3r":
        return cameras_from_geometry(geometry, masks, config)
    if backend == "transforms":
        matrices, angle_x, source = transforms
        return from_transforms(matrices, angle_x, source, (width, height), masks, config)
    if backend == "builtin":
        return builtin(frames, masks, config, threads)
    raise ValueError(f"cameras: backend {backend!r}: expected dust3r, transforms or builtin")
