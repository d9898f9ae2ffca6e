"""The builtin view generator: each frame's smoke lifted about a depth proxy and re-rendered at the offsets.

A 2.5-D lifting (no download): the smoke image's rows are placed at the depth of the frame's
smoke points (or a vertical plane through the smoke's axis) and splatted into the orbiting
cameras. Pure numpy / OpenCV.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from wildsmoke.cameras.points import vertical_plane_depths
from wildsmoke.core.geometry import MIN_DEPTH, pixel_bins, pixel_centres, view_rays
from wildsmoke.views.schedule import Views, ViewsConfig, orbit_pose

# ---------------------------------------------------------------------------------------------
# Numerical guards (each used at the line it protects).
# ---------------------------------------------------------------------------------------------
# Opacity is clipped to at most this before tau = -log(1 - alpha): tau <= 9.2, so opacity near 1
# (dense smoke, saturated masks) gives a finite optical depth instead of Inf.
MAX_ALPHA = 1.0 - 1e-4

# Opacity below which a pixel's colour (radiance per unit opacity, smoke / alpha) is not measured:
# there the colour is taken as smoke / ALPHA_FLOOR, a bias that only affects pixels that add
# less than 1e-4 to the opacity of any view.
ALPHA_FLOOR = 1e-4

# Optical depth below which a splatted pixel's colour is not normalised (no smoke arrived).
TAU_FLOOR = 1e-8

# Total weight below which the point-depth interpolation is not normalised; the prior weight
# (ViewsConfig.depth_prior) is always larger, so this only guards a zero prior.
WEIGHT_FLOOR = 1e-12

# Fewest per-frame points a frame needs for its depth proxy to come from them (fewer: the
# initial points): a handful of surface points cannot describe a plume's depth.
MIN_FRAME_POINTS = 10


# ---------------------------------------------------------------------------------------------
# Builtin generator
# ---------------------------------------------------------------------------------------------
def _row_runs(inside: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Connected horizontal runs of a boolean mask (H,W).

    Returns (run label per inside pixel (P,), flat pixel index (P,), run (first, last) columns (R,2)).
    """
    height, width = inside.shape
    flat = np.flatnonzero(inside)
    if flat.size == 0:
        return np.zeros(0, np.int64), flat, np.zeros((0, 2), np.int64)
    cols = flat % width
    starts = np.ones(flat.size, bool)
    starts[1:] = (np.diff(flat) != 1) | (cols[1:] == 0)
    label = np.cumsum(starts) - 1
    first = cols[starts]
    last = np.append(cols[np.flatnonzero(starts)[1:] - 1], cols[-1])
    return label, flat, np.stack([first, last], axis=1)


def _depth_proxy(
    points: np.ndarray,
    c2w: np.ndarray,
    k: np.ndarray,
    height: int,
    width: int,
    centre: np.ndarray,
    radius: float,
    config: ViewsConfig,
) -> np.ndarray:
    """Per-pixel smoke depth (H,W), world units along -z_c.

    Gaussian-weighted mean (radius ``radius`` x max(H, W)) of the depths of the points projected
    into the frame, pulled towards the vertical plane through ``centre``
    (:func:`wildsmoke.cameras.points.vertical_plane_depths`) with the weight ``config.depth_prior``.
    """
    plane = vertical_plane_depths(c2w, k, pixel_centres(height, width), centre).reshape(height, width)
    index, depth = pixel_bins(points, c2w, k, height, width)
    weight = np.bincount(index, minlength=height * width).reshape(height, width).astype(np.float32)
    summed = np.bincount(index, depth, minlength=height * width).reshape(height, width).astype(np.float32)
    sigma = radius * max(height, width)
    weight = cv2.GaussianBlur(weight, (0, 0), sigma, borderType=cv2.BORDER_CONSTANT)
    summed = cv2.GaussianBlur(summed, (0, 0), sigma, borderType=cv2.BORDER_CONSTANT)
    # Scale the blurred counts so that one isolated point has weight 1 at its own pixel.
    peak = 2.0 * math.pi * sigma**2
    total = peak * weight + config.depth_prior
    return (peak * summed + config.depth_prior * plane) / np.maximum(total, WEIGHT_FLOOR)


@dataclass(frozen=True)
class _Rows:
    """One frame's smoke pixels (P of them) as members of row cross-sections.

    centre_ray (P,3): camera-space direction (z_c = -1) through the centre of the pixel's row run,
    at the pixel's row; offset (P,) px from that centre along the row; depth (P,) of the run
    centre along -z_c, world units; relief (P,) the pixel's own depth proxy minus that depth;
    spread_px (P,) the half-range of the centre's depth, in px at the run's depth
    (spread_px * depth / fx world units); tau (P,) optical depth; colour (P,) radiance per unit
    opacity.
    """

    centre_ray: np.ndarray
    offset: np.ndarray
    depth: np.ndarray
    relief: np.ndarray
    spread_px: np.ndarray
    tau: np.ndarray
    colour: np.ndarray


def _rows(
    smoke: np.ndarray,
    alpha: np.ndarray,
    c2w: np.ndarray,
    k: np.ndarray,
    points: np.ndarray,
    centre: np.ndarray,
    radius: float,
    config: ViewsConfig,
) -> _Rows:
    """Lift one frame (H,W): every row run of the silhouette is a cross-section centred on its
    middle pixel, at the depth proxy there (:func:`_depth_proxy` of ``points`` with ``radius``);
    smoke pixels outside the silhouette are single-pixel cross-sections at their own depth proxy."""
    height, width = alpha.shape
    blurred = cv2.GaussianBlur(alpha, (0, 0), config.silhouette_blur) if config.silhouette_blur > 0 else alpha
    silhouette = blurred > config.silhouette_alpha
    label, run_pixels, runs = _row_runs(silhouette)
    flat = np.flatnonzero(silhouette.ravel() | (alpha.ravel() > 0))
    depth_map = _depth_proxy(points, c2w, k, height, width, centre, radius, config).ravel()
    pixel_depth = depth_map[flat]
    depth = pixel_depth.copy()
    centre_col = flat % width + 0.5
    radius = np.full(flat.size, 0.5)
    if run_pixels.size:
        in_run = np.searchsorted(flat, run_pixels)  # run pixels are a subset of flat, both sorted
        centre_col[in_run] = (0.5 * (runs[:, 0] + runs[:, 1] + 1.0))[label]
        radius[in_run] = (0.5 * (runs[:, 1] - runs[:, 0] + 1.0))[label]
        middle = run_pixels - run_pixels % width + np.floor(centre_col[in_run]).astype(np.int64)
        depth[in_run] = depth_map[middle]
    row = flat // width + 0.5
    centre_ray = view_rays(k, np.stack([centre_col, row], axis=1))
    a = alpha.ravel()[flat]
    return _Rows(
        centre_ray=centre_ray,
        offset=flat % width + 0.5 - centre_col,
        depth=depth,
        relief=pixel_depth - depth,
        spread_px=config.depth_spread * radius,
        tau=-np.log1p(-np.minimum(a, MAX_ALPHA)),
        colour=np.clip(smoke.ravel()[flat] / np.maximum(a, ALPHA_FLOOR), 0.0, 1.0).astype(np.float32),
    )


def _splat(u: np.ndarray, v: np.ndarray, values: list[np.ndarray], height: int, width: int) -> np.ndarray:
    """Bilinear splat of channels ``values`` (each (M,)) at pixel coordinates (u, v) (M,) -> (C,H,W).

    Coordinates are clipped into a one-pixel frame around the image (cropped afterwards), so
    what lands outside the image is dropped without masking.
    """
    x = np.clip(u - 0.5, -1.0, width)
    y = np.clip(v - 0.5, -1.0, height)
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = x - x0, y - y0
    stride = width + 3  # padded columns: -1 .. width + 1
    base = (y0.astype(np.int64) + 1) * stride + x0.astype(np.int64) + 1
    index = np.concatenate([base, base + 1, base + stride, base + stride + 1])
    weight = np.concatenate([(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy])
    size = (height + 3) * stride
    layers = [np.bincount(index, weight * np.tile(c, 4), minlength=size) for c in values]
    return np.stack(layers).reshape(len(values), height + 3, stride)[:, 1 : height + 1, 1 : width + 1]


def _view(
    rows: _Rows, source: np.ndarray, target: np.ndarray, k: np.ndarray, height: int, width: int, config: ViewsConfig
) -> tuple[np.ndarray, np.ndarray]:
    """Render the cross-sections of camera ``source`` (4,4) in camera ``target`` (4,4) -> (smoke, alpha) (H,W).

    A cross-section is radially symmetric about its centre, so the target sees its row profile
    unchanged, laid out along the target's x axis about the moved centre; each pixel's relief
    (its depth proxy minus the centre's) moves it along its own source ray. The centre's depth is
    uncertain by +-spread: L depth hypotheses, each splatted (bilinear; optical depth scaled by
    the ratio of pixel footprints) and composited on its own, are averaged in opacity and
    radiance. L keeps neighbouring hypotheses ``sample_spacing`` px apart in the target.
    """
    rel = target[:3, :3].T @ source[:3, :3]
    shift = target[:3, :3].T @ (source[:3, 3] - target[:3, 3])
    sine = math.sqrt(max(1.0 - ((np.trace(rel) - 1.0) / 2.0) ** 2, 0.0))
    widest = float(rows.spread_px.max(initial=0.0))
    count = int(np.clip(math.ceil(2.0 * widest * sine / config.sample_spacing), 1, config.max_samples))
    # In target coordinates a pixel's point is z * (centre ray + across * x axis), z the centre's
    # depth hypothesis, plus relief * (its source ray) + shift.
    across = rows.offset / k[0, 0]  # lateral offset from the centre per unit depth
    ray = rows.centre_ray @ rel.T
    ray[:, 0] += across
    pixel_ray = rows.centre_ray.copy()
    pixel_ray[:, 0] += across
    bump = rows.relief[:, None] * (pixel_ray @ rel.T) + shift
    rx, ry, rz = (np.ascontiguousarray(ray[:, i], np.float32) for i in range(3))
    sx, sy, sz = (np.ascontiguousarray(bump[:, i], np.float32) for i in range(3))
    fx, fy, cx, cy = (np.float32(c) for c in (k[0, 0], k[1, 1], k[0, 2], k[1, 2]))
    depth0 = rows.depth.astype(np.float32)
    spread = (rows.spread_px * rows.depth / k[0, 0]).astype(np.float32)
    tau0 = rows.tau.astype(np.float32)
    relief = rows.relief.astype(np.float32)
    smoke = np.zeros((height, width))
    alpha = np.zeros((height, width))
    for s in ((2.0 * np.arange(count) + 1.0) / count - 1.0).astype(np.float32):
        z = depth0 + s * spread
        depth = -(rz * z + sz)
        ahead = depth > MIN_DEPTH
        inv = np.float32(1.0) / np.where(ahead, depth, np.float32(1.0))
        u = fx * (rx * z + sx) * inv + cx
        v = cy - fy * (ry * z + sy) * inv
        tau = np.where(ahead, tau0 * ((z + relief) * inv) ** 2, np.float32(0.0))
        layers = _splat(u, v, [tau, tau * rows.colour], height, width)
        opacity = -np.expm1(-layers[0])
        alpha += opacity
        smoke += np.clip(layers[1] / np.maximum(layers[0], TAU_FLOOR), 0.0, 1.0) * opacity
    return (smoke / count).astype(np.float32), (alpha / count).astype(np.float32)


def builtin(
    smoke: np.ndarray,
    alpha: np.ndarray,
    c2w: np.ndarray,
    k: np.ndarray,
    points: np.ndarray,
    config: ViewsConfig = ViewsConfig(),
    frame_points: list[np.ndarray] | None = None,
) -> Views:
    """Novel views of every frame at ``config.offsets`` about the centre of ``points``.

    smoke, alpha: (T,H,W) in [0,1], premultiplied radiance and opacity; c2w (T,4,4) OpenGL;
    k (T,3,3) or (3,3) px; points (N,3) initial smoke points (world units); frame_points:
    optional per frame (P_t,3) smoke points measured in that frame (DUSt3R's surface points):
    a frame with at least MIN_FRAME_POINTS of them takes its depth proxy from them instead of
    from ``points`` (the orbit centre stays the centre of ``points``): the initial points
    describe frame 0, and the plume bends away from them.

    Method: each image row's smoke run (alpha blurred by ``silhouette_blur`` above
    ``silhouette_alpha``; every other smoke pixel is a run of its own) is a radially symmetric
    cross-section, centred on the run's middle pixel at the depth proxy: the depths of the points
    projected into the frame, Gaussian-interpolated (``depth_radius`` for a frame's own points,
    ``initial_depth_radius`` for the initial ones) over the vertical plane through their centre
    (weight ``depth_prior``). An offset camera sees such a section's row
    profile unchanged about its moved centre, each pixel displaced along its own ray by its
    relief (its depth proxy minus the centre's). The centre's depth is uncertain by
    +-``depth_spread`` x the run's half-width: the view averages, in opacity and radiance, renders
    at evenly spread centre depths (``sample_spacing`` px apart, at most ``max_samples``). Each
    render splats every pixel's optical depth -log(1 - alpha) (bilinear, scaled by the change of
    pixel footprint) with its colour smoke / alpha; opacity = 1 - exp(-tau), radiance = the
    optical-depth-weighted colour x opacity.
    """
    smoke = np.asarray(smoke, np.float32)
    alpha = np.clip(np.asarray(alpha, np.float32), 0.0, 1.0)
    c2w = np.asarray(c2w, np.float64)
    points = np.asarray(points, np.float64).reshape(-1, 3)
    if smoke.ndim != 3 or alpha.shape != smoke.shape:
        raise ValueError(f"views: smoke {smoke.shape} and alpha {alpha.shape}: expected equal (T,H,W)")
    frames, height, width = smoke.shape
    k = np.broadcast_to(np.asarray(k, np.float64), (frames, 3, 3))
    if c2w.shape != (frames, 4, 4):
        raise ValueError(f"views: c2w {c2w.shape}: expected ({frames}, 4, 4) for smoke {smoke.shape}")
    if points.shape[0] == 0:
        raise ValueError("views: points (0, 3): expected at least one initial smoke point (the orbit centre)")
    if frame_points is not None and len(frame_points) != frames:
        raise ValueError(f"views: {len(frame_points)} frame_points arrays: expected one per frame ({frames})")
    centre = points.mean(axis=0)
    offsets = np.asarray(config.offsets, np.float64)
    images = np.zeros((frames, len(offsets), height, width), np.float32)
    alphas = np.zeros_like(images)
    poses = np.zeros((frames, len(offsets), 4, 4))
    for t in range(frames):
        own = None if frame_points is None else np.asarray(frame_points[t], np.float64).reshape(-1, 3)
        if own is not None and len(own) >= MIN_FRAME_POINTS:
            depth_points, radius = own, config.depth_radius
        else:
            depth_points, radius = points, config.initial_depth_radius
        rows = _rows(smoke[t], alpha[t], c2w[t], k[t], depth_points, centre, radius, config)
        for i, azimuth in enumerate(offsets):
            poses[t, i] = orbit_pose(c2w[t], centre, azimuth, config.elevation_deg)
            images[t, i], alphas[t, i] = _view(rows, c2w[t], poses[t, i], k[t], height, width, config)
    return Views(images=images, alpha=alphas, c2w=poses, offsets=offsets)
