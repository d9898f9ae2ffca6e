"""The transforms backend: calibrated NeRF-style cameras, then smoke points from the masks."""

from __future__ import annotations

import math

import numpy as np

from wildsmoke.cameras.model import CameraConfig, Cameras
from wildsmoke.cameras.points import points_from_views, resize_masks
from wildsmoke.cameras.world import fill_points, normalise_world
from wildsmoke.core.geometry import nearest_rotation

# Smallest field of view (rad) accepted for ``camera_angle_x``: tan(fov/2) stays away from 0 and
# from infinity (fov < pi - MIN_FOV).
MIN_FOV = 1e-3


def from_transforms(
    transform_matrices: np.ndarray,
    camera_angle_x: float | np.ndarray,
    source: tuple[int, int],
    working: tuple[int, int],
    masks: np.ndarray,
    config: CameraConfig = CameraConfig(),
) -> Cameras:
    """Calibrated cameras (NeRF ``transform_matrix`` camera-to-world = OpenGL).

    transform_matrices (T,4,4) or (4,4) (one static camera for all T mask frames);
    camera_angle_x (rad) scalar or (T,); source (W,H) px the calibration refers to; working
    (W,H) px; masks (T,H',W') soft in [0,1]. Focal ``0.5 W_src / tan(angle/2)`` rescaled to the
    working size, principal point at the image centre. Points: :func:`points_from_views`
    (the smoke's axis triangulated from the masks when the cameras move), else the
    single-view fallback at the scene centre's depth (where the principal axes meet, else the
    calibrated world origin's depth, or ``single_view_depth``). The calibrated world's +y is
    kept as up.
    """
    masks = np.asarray(masks)
    if masks.ndim != 3:
        raise ValueError(f"masks must be (T,H,W), got {masks.shape}")
    t_n = len(masks)
    tm = np.asarray(transform_matrices, np.float64)
    if tm.shape == (4, 4):
        tm = np.repeat(tm[None], t_n, axis=0)
    if tm.shape != (t_n, 4, 4):
        raise ValueError(f"transform_matrices has shape {tm.shape}, expected ({t_n},4,4) (T = masks frames)")
    if not np.all(np.isfinite(tm)):
        raise ValueError("transform_matrices contain NaN or inf")
    angle = np.broadcast_to(np.asarray(camera_angle_x, np.float64), (t_n,))
    if np.any(angle < MIN_FOV) or np.any(angle > math.pi - MIN_FOV):
        raise ValueError(f"camera_angle_x must be in ({MIN_FOV}, pi - {MIN_FOV}) rad")
    ws, hs = float(source[0]), float(source[1])
    width, height = int(working[0]), int(working[1])
    if min(ws, hs, width, height) < 1:
        raise ValueError(f"source and working sizes must be (W,H) >= 1 px, got {source}, {working}")
    f_src = 0.5 * ws / np.tan(0.5 * angle)
    k = np.zeros((t_n, 3, 3))
    k[:, 0, 0] = f_src * width / ws
    k[:, 1, 1] = f_src * height / hs
    k[:, 0, 2], k[:, 1, 2], k[:, 2, 2] = width / 2.0, height / 2.0, 1.0
    c2w = tm.copy()
    c2w[:, :3, :3] = np.stack([nearest_rotation(r) for r in tm[:, :3, :3]])  # drop any scale
    smoke = resize_masks(masks, height, width) > config.mask_threshold
    found, notes = points_from_views(c2w, k, smoke, config, world_origin_hint=True)
    points = fill_points(found, config, notes, "transforms")
    c2w, points, sim, n2 = normalise_world(c2w, points, level=False)
    return Cameras(c2w, k, points, width, height, "transforms", notes + n2, sim)
