"""DUSt3R's global alignment as our geometry: cameras at the working size and each pixel's depth.

The geometry stage makes this once from ``dust3r.npz`` (:mod:`wildsmoke.io.dust3r` reads and
checks the file); the masks stage completes its masks with the depth and the cameras stage
picks its smoke points from the pointmap (:func:`wildsmoke.cameras.dust3r.cameras_from_geometry`).
Everything here is in DUSt3R's own world flipped by F (the world that ``cameras.h5``'s
``source_to_world`` maps to the normalised one): it needs no smoke mask. The depth keeps
``conf_threshold``: the cameras stage's fallback for too few smoke points (``cameras.conf_steps``)
lowers its own threshold only, so its ``cameras.h5`` depth may measure more pixels than this one.
Pure numpy / OpenCV.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from wildsmoke.core.geometry import MIN_DEPTH, MIN_FOCAL_PX, POINT_FLIP, opencv_to_opengl
from wildsmoke.settings import check_settings, setting

# Smallest raw DUSt3R confidence (DUSt3R's confidence is 1 + exp(x) >= 1).
DUST3R_MIN_CONF = 1.0


@dataclass(frozen=True)
class GeometryConfig:
    """Settings of the geometry stage."""

    conf_threshold: float = setting(
        2.0, "a pointmap pixel is measured where DUSt3R's raw confidence is above this", minimum=DUST3R_MIN_CONF
    )

    def __post_init__(self):
        check_settings(self)


@dataclass(frozen=True)
class Geometry:
    """A DUSt3R alignment in the F-flipped DUSt3R world (module docs).

    c2w (T,4,4) float64 OpenGL camera-to-world; K (T,3,3) float64 px of the working size
    ``(width, height)``; depth (T,H,W) float32 each working pixel's depth along its camera's view
    axis (DUSt3R's world units), NaN where conf <= ``conf_threshold``, not finite or not in front;
    pts3d (T,h,w,3) the checked pointmap, DUSt3R's OpenCV world (NaN: a dropped pixel); conf
    (T,h,w) raw confidence (>= 1); notes: what was unusual, in words.
    """

    c2w: np.ndarray
    K: np.ndarray
    depth: np.ndarray
    pts3d: np.ndarray
    conf: np.ndarray
    conf_threshold: float
    width: int
    height: int
    notes: tuple[str, ...] = ()


def dust3r_geometry(
    poses: np.ndarray,
    focals: np.ndarray,
    pp: np.ndarray,
    pts3d: np.ndarray,
    conf: np.ndarray,
    working_size: tuple[int, int],
    config: GeometryConfig = GeometryConfig(),
) -> Geometry:
    """The :class:`Geometry` of a DUSt3R global alignment (the arrays of ``dust3r.npz``, DESIGN.md).

    poses (N,4,4) OpenCV cam-to-world in DUSt3R's world; focals (N,) or (N,1) and pp (N,2) in
    px of the pointmap size (h,w); pts3d (N,h,w,3); conf (N,h,w) raw (>= 1); working_size (W,H)
    px. Cameras: ``C_gl = F C_cv F`` with F = diag(1,-1,-1,1); intrinsics scaled by (W/w, H/h);
    depth: :func:`dust3r_depth` at ``config.conf_threshold``.
    """
    poses = np.asarray(poses, np.float64)
    focals = np.asarray(focals, np.float64).reshape(-1)
    pp = np.asarray(pp, np.float64)
    pts3d = np.asarray(pts3d)
    conf = np.asarray(conf)
    n = len(poses)
    if poses.shape != (n, 4, 4):
        raise ValueError(f"poses must be (N,4,4), got {poses.shape}")
    if pts3d.ndim != 4 or pts3d.shape[-1] != 3 or min(pts3d.shape[1:3]) < 1:
        raise ValueError(f"pts3d must be (N,h,w,3) with h, w >= 1, got {pts3d.shape}")
    hp, wp = pts3d.shape[1:3]
    for name, arr, shape in (
        ("focals", focals, (n,)),
        ("pp", pp, (n, 2)),
        ("pts3d", pts3d, (n, hp, wp, 3)),
        ("conf", conf, (n, hp, wp)),
    ):
        if arr.shape != shape:
            raise ValueError(f"dust3r.npz: {name} has shape {arr.shape}, expected {shape} (N = {n} poses)")
    if not (np.all(np.isfinite(poses)) and np.all(np.isfinite(focals)) and np.all(np.isfinite(pp))):
        raise ValueError("dust3r.npz: poses, focals or pp contain NaN or inf")
    if np.any(focals <= MIN_FOCAL_PX):
        raise ValueError(f"dust3r.npz: focals must be positive, min {focals.min()}")
    width, height = int(working_size[0]), int(working_size[1])
    if min(width, height) < 1:
        raise ValueError(f"working_size must be (W,H) >= 1 px, got {working_size}")
    notes = []
    sx, sy = width / wp, height / hp
    if abs(sx / sy - 1.0) > 0.01:
        notes.append(f"working aspect differs from the pointmap's ({sx:.3f} vs {sy:.3f}): non-square rescale")
    k = np.zeros((n, 3, 3))
    k[:, 0, 0], k[:, 1, 1] = focals * sx, focals * sy
    k[:, 0, 2], k[:, 1, 2] = pp[:, 0] * sx, pp[:, 1] * sy
    k[:, 2, 2] = 1.0
    c2w = opencv_to_opengl(poses)
    thr = float(config.conf_threshold)
    depth = dust3r_depth(pts3d, conf, c2w, np.eye(4), thr, (width, height))
    return Geometry(c2w, k, depth, pts3d, conf, thr, width, height, tuple(notes))


def dust3r_depth(
    pts3d: np.ndarray,
    conf: np.ndarray,
    c2w: np.ndarray,
    source_to_world: np.ndarray,
    conf_threshold: float,
    working_size: tuple[int, int],
) -> np.ndarray:
    """Each pixel's depth (T,H,W) float32 along its camera's view axis, world units, from the pointmaps.

    pts3d (T,h,w,3) DUSt3R (OpenCV) world; conf (T,h,w) raw; c2w (T,4,4) OpenGL cameras in the
    world that ``source_to_world`` (a similarity) maps the flipped DUSt3R world to (the identity:
    the flipped DUSt3R world itself); working_size (W,H). Pixels with conf <= ``conf_threshold``,
    non-finite points or points on or behind the camera are NaN. A pointmap of another size is
    resampled to the nearest pixel (interpolating would blend the smoke's depth with the
    background's across its edge).
    """
    width, height = int(working_size[0]), int(working_size[1])
    out = np.full((len(pts3d), height, width), np.nan, np.float32)
    for t in range(len(pts3d)):
        world = (pts3d[t].astype(np.float64) * POINT_FLIP) @ source_to_world[:3, :3].T + source_to_world[:3, 3]
        depth = -((world - c2w[t, :3, 3]) @ c2w[t, :3, :3])[..., 2]
        good = (conf[t] > conf_threshold) & np.isfinite(depth) & (depth > MIN_DEPTH)
        depth = np.where(good, depth, np.nan).astype(np.float32)
        out[t] = depth if depth.shape == (height, width) else cv2.resize(depth, (width, height), interpolation=cv2.INTER_NEAREST)
    return out
