"""Multi-view supervision from a single video (paper Sec. 3.3, App. A.4-A.5). Pure numerics, no I/O.

The paper asks SV4D 2.0 for novel views of every clip at azimuth offsets [-10, 10, 20, 30] deg
relative to each frame's camera, about the centre of the initial point cloud. Here:

- :func:`orbit_pose` turns a camera about a pivot (App. A.4); :func:`clips` splits a video into
  clips that share one frame; :func:`frame_weights` down-weights late generated frames (App. A.5).
- :func:`builtin` makes the novel views without downloaded weights: each image row's smoke run
  is a radially symmetric cross-section whose centre sits at a depth proxy (the points' depths
  over a vertical plane through their centre); each offset camera sees it with its centre
  moved, composited as an emission-absorption medium and averaged over a range of centre depths.
- :func:`import_sv4d` converts real SV4D 2.0 outputs (white background, 576x576) to smoke on black.
- :func:`render_density` ray-marches a density volume (the ground truth of the synthetic scenes)
  so that views can be scored; :func:`view_scores` (SSIM from ``metrics``) and :func:`contact_sheet` score
  and show them.

Conventions: cameras are OpenGL camera-to-world 4x4 (x right, y up, looking along -z), ``K`` 3x3
in pixels, pixel (col j, row i) covers [j, j+1) x [i, i+1); a world point ``X`` projects with
``x_c = R^T (X - C)``, ``u = fx x_c / (-z_c) + cx``, ``v = cy - fy y_c / (-z_c)``. Smoke images are
premultiplied grey radiance on black ``smoke (H,W)`` with opacity ``alpha (H,W)``, both in [0, 1].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from wildsmoke.cameras import MIN_DEPTH, camera_rays_gl, pixel_bins, pixel_centres, vertical_plane_depths, view_rays
from wildsmoke.imaging import resize_stack, to_gray
from wildsmoke.metrics import psnr, ssim
from wildsmoke.preview import pick_frames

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
# Ray-direction components smaller than this are treated as parallel to a box face.
DIRECTION_FLOOR = 1e-12
# SV4D import: (1 - smoke colour) is floored here before dividing; a colour this close to the
# white background (within 2%) cannot be told from it, and opacity is underestimated there.
MIN_COLOUR_CONTRAST = 0.02
# Rays x samples per chunk of the ray marcher: bounds its memory to about 200 MB.
MARCH_CHUNK = 1 << 21
# Fewest per-frame points a frame needs for its depth proxy to come from them (fewer: the
# initial points): a handful of surface points cannot describe a plume's depth.
MIN_FRAME_POINTS = 10
# SV4D azimuths (deg) closer than this to a wanted offset are taken as that offset.
AZIMUTH_TOLERANCE_DEG = 0.5
# Shading of render_density, fitted on dev_light's input frames (see fit_shading): emission per
# unit optical depth = SHADING_AMBIENT + SHADING_LIGHT * (transmittance to the top of the grid).
SHADING_LIGHT = 0.350
SHADING_AMBIENT = 0.600


@dataclass(frozen=True)
class ViewsConfig:
    """Settings of the views stage (units and ranges in the comments)."""

    # deg, azimuth offsets, each in [-180, 180]: three each side of the input path, so that a novel
    # camera on either side is near some. The paper asks SV4D 2.0 for -10, 10, 20, 30; set those
    # (or whatever was generated) when importing SV4D videos. Against the paper's four, the
    # asset bench's dev_light / dev_dense / toy scored novel view 27.75 / 22.17 / 30.67 dB against
    # 27.55 / 22.06 / 30.47, future at the input view 23.63 / 23.95 / 29.70 against 23.50 / 23.96 /
    # 29.56 and at the novel view 23.10 / 19.27 / 24.29 against 22.49 / 18.69 / 23.94 (3a1151c);
    # the visual stage takes about 1.5x as long.
    offsets: tuple[float, ...] = (-30.0, -20.0, -10.0, 10.0, 20.0, 30.0)
    elevation_deg: float = 0.0  # deg, pitch offset of every view, [-90, 90]
    clip_length: int = 21  # frames per generated clip (SV4D 2.0: 21), >= 2
    decay: float = 0.02  # k, 1/frame, >= 0
    min_weight: float = 0.0  # w_min, [0, 1]
    silhouette_alpha: float = 0.01  # opacity above which a (blurred) pixel is inside the silhouette, (0, 1)
    silhouette_blur: float = 1.0  # px, Gaussian sigma applied to alpha before thresholding, >= 0
    depth_spread: float = 0.5  # half-range of a cross-section centre's depth / its half-width, >= 0
    sample_spacing: float = 2.0  # px, target-image spacing of the depth hypotheses, (0, 4]
    max_samples: int = 8  # depth hypotheses per view at most, >= 1
    # Gaussian radius of the point-depth interpolation, fraction of max(H, W), > 0, where a frame
    # has its own surface points. 0.05 follows the plume's relief better than 0.1 there: smoke
    # PSNR of the views at -10/10/20/30 deg +0.2/+0.1/+0.4/+0.7 dB on toy, +0.3/+0.1/+0.4/+0.5
    # on dev_light, -0.0/+0.3/+0.4/+0.3 on dev_dense (against the ground truth rendered at the
    # same cameras).
    depth_radius: float = 0.05
    # The same radius where the depths come from the initial points (frame 0's smoke, 100-300
    # points): 0.05 there cost ScalarFlow's novel view at train02 0.9 dB (21.64 -> 20.75).
    initial_depth_radius: float = 0.1
    depth_prior: float = 1.0  # weight of the centre's depth against the points (sum of Gaussian weights), > 0


@dataclass(frozen=True)
class Views:
    """Novel views: ``images``, ``alpha`` (T,V,H,W) in [0,1]; cameras ``c2w`` (T,V,4,4); ``offsets`` (V,) deg."""

    images: np.ndarray
    alpha: np.ndarray
    c2w: np.ndarray
    offsets: np.ndarray


def check_config(config: ViewsConfig) -> None:
    """Raise ValueError naming the first setting outside its range."""
    checks = [
        ("offsets", len(config.offsets) >= 1 and all(-180 <= o <= 180 for o in config.offsets),
         "1+ values in [-180, 180]"),
        ("elevation_deg", -90 <= config.elevation_deg <= 90, "in [-90, 90]"),
        ("clip_length", config.clip_length >= 2, ">= 2"),
        ("decay", config.decay >= 0, ">= 0"),
        ("min_weight", 0 <= config.min_weight <= 1, "in [0, 1]"),
        ("silhouette_alpha", 0 < config.silhouette_alpha < 1, "in (0, 1)"),
        ("silhouette_blur", config.silhouette_blur >= 0, ">= 0"),
        ("depth_spread", config.depth_spread >= 0, ">= 0"),
        ("sample_spacing", 0 < config.sample_spacing <= 4, "in (0, 4]"),
        ("max_samples", config.max_samples >= 1, ">= 1"),
        ("depth_radius", config.depth_radius > 0, "> 0"),
        ("initial_depth_radius", config.initial_depth_radius > 0, "> 0"),
        ("depth_prior", config.depth_prior > 0, "> 0"),
    ]
    for name, ok, expected in checks:
        if not ok:
            raise ValueError(f"views: {name} = {getattr(config, name)!r}: expected {expected}")


# ---------------------------------------------------------------------------------------------
# Poses, clips, weights (App. A.4-A.5)
# ---------------------------------------------------------------------------------------------
def orbit_pose(c2w: np.ndarray, centre: np.ndarray, azimuth_deg: float, elevation_deg: float = 0.0) -> np.ndarray:
    """Camera ``c2w`` (4,4) turned about the world point ``centre`` (3,) (App. A.4).

    World-space rotation dR = R_y(azimuth) R_x(elevation): R_t = dR R_0, t_t = dR (t_0 - c) + c.
    Positive azimuth turns a camera on the +z axis towards +x. Returns (4,4).
    """
    phi, theta = math.radians(azimuth_deg), math.radians(elevation_deg)
    ry = np.array([[math.cos(phi), 0.0, math.sin(phi)], [0.0, 1.0, 0.0], [-math.sin(phi), 0.0, math.cos(phi)]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, math.cos(theta), -math.sin(theta)], [0.0, math.sin(theta), math.cos(theta)]])
    d_r = ry @ rx
    c2w = np.asarray(c2w, np.float64)
    centre = np.asarray(centre, np.float64)
    out = np.eye(4)
    out[:3, :3] = d_r @ c2w[:3, :3]
    out[:3, 3] = d_r @ (c2w[:3, 3] - centre) + centre
    return out


def clips(total: int, length: int = 21) -> list[tuple[int, int]]:
    """Clips ``(first, last)`` (both inclusive) of ``length`` frames covering frames 0 .. total-1.

    Neighbouring clips share one frame: the last frame of a clip is the first, the conditioning
    frame, of the next (``clips(64) == [(0, 20), (20, 40), (40, 60), (60, 63)]``); the last clip
    may be shorter. ``total = 0`` gives no clips.
    """
    if length < 2:
        raise ValueError(f"clips: length = {length}: expected >= 2 (clips overlap by one frame)")
    if total < 0:
        raise ValueError(f"clips: total = {total}: expected >= 0")
    out, first = [], 0
    while total > 0:
        last = min(first + length - 1, total - 1)
        out.append((first, last))
        if last == total - 1:
            break
        first = last
    return out


def frame_weights(total: int, length: int = 21, decay: float = 0.02, min_weight: float = 0.0) -> np.ndarray:
    """Loss weight of every frame's generated views (App. A.5), (total,) float32 in [min_weight, 1].

    ``w_t = w_min + (1 - w_min) exp(-k (t - t0))``, t0 the first frame of the clip that frame t
    belongs to (a frame shared by two clips belongs to the clip it starts: weight 1).
    """
    if not 0.0 <= min_weight <= 1.0 or decay < 0:
        raise ValueError(f"frame_weights: decay = {decay} (>= 0), min_weight = {min_weight} (in [0, 1])")
    t0 = np.zeros(total, np.int64)
    for first, last in clips(total, length):
        t0[first: last + 1] = first  # a later clip overwrites the frame it shares with this one
    t = np.arange(total)
    return (min_weight + (1.0 - min_weight) * np.exp(-decay * (t - t0))).astype(np.float32)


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


def _depth_proxy(points: np.ndarray, c2w: np.ndarray, k: np.ndarray, height: int, width: int,
                 centre: np.ndarray, radius: float, config: ViewsConfig) -> np.ndarray:
    """Per-pixel smoke depth (H,W), world units along -z_c.

    Gaussian-weighted mean (radius ``radius`` x max(H, W)) of the depths of the points projected
    into the frame, pulled towards the vertical plane through ``centre``
    (:func:`wildsmoke.cameras.vertical_plane_depths`) with the weight ``config.depth_prior``.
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


def _rows(smoke: np.ndarray, alpha: np.ndarray, c2w: np.ndarray, k: np.ndarray, points: np.ndarray,
          centre: np.ndarray, radius: float, config: ViewsConfig) -> _Rows:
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
        middle = (run_pixels - run_pixels % width + np.floor(centre_col[in_run]).astype(np.int64))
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
    return np.stack(layers).reshape(len(values), height + 3, stride)[:, 1: height + 1, 1: width + 1]


def _view(rows: _Rows, source: np.ndarray, target: np.ndarray, k: np.ndarray, height: int, width: int,
          config: ViewsConfig) -> tuple[np.ndarray, np.ndarray]:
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


def builtin(smoke: np.ndarray, alpha: np.ndarray, c2w: np.ndarray, k: np.ndarray, points: np.ndarray,
            config: ViewsConfig = ViewsConfig(), frame_points: list[np.ndarray] | None = None) -> Views:
    """Novel views of every frame at ``config.offsets`` about the centre of ``points``.

    smoke, alpha: (T,H,W) in [0,1], premultiplied radiance and opacity; c2w (T,4,4) OpenGL;
    k (T,3,3) or (3,3) px; points (N,3) initial smoke points (world units); frame_points:
    optional per frame (P_t,3) smoke points measured in that frame (DUSt3R's surface points):
    a frame with at least MIN_FRAME_POINTS of them takes its depth proxy from them instead of
    from ``points`` (the orbit centre stays the centre of ``points``). On dev_light that lifts
    the views' smoke PSNR at -10/10/20/30 deg from 27.4/26.7/23.7/21.9 to 28.3/29.1/27.3/25.4 dB:
    the initial points describe frame 0, and the plume bends away from them.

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
    check_config(config)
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


# ---------------------------------------------------------------------------------------------
# SV4D 2.0 import
# ---------------------------------------------------------------------------------------------
def import_sv4d(videos: dict[float, np.ndarray], working_size: tuple[int, int],
                offsets: tuple[float, ...] = ViewsConfig.offsets,
                smoke_colour: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """SV4D 2.0 clips on white -> premultiplied smoke on black at the working size.

    videos: azimuth (deg, relative to the input view) -> float RGB frames (t,576,576,3) in [0,1]
    (any square size is accepted);
    every azimuth of ``offsets`` must be present (within 0.5 deg; others are ignored), else
    ValueError naming the missing ones. working_size: (H, W) px. Returns (images, alpha), each
    (t, V, H, W) float32 in [0,1], views in the order of ``offsets``.

    Model: grey observed = 1 * (1 - a) + r over a white background. Assumption separating a and
    r: the smoke has one colour c (radiance per unit opacity, ``smoke_colour``), so r = c a and
    a = (1 - observed) / (1 - c). c = 0 (the default) is dark smoke: a = 1 - observed, r = 0; for
    grey smoke pass the conditioning frame's colour, sum(smoke) / sum(alpha). Colours within 2%
    of white are floored at 1 - c = 0.02 (opacity then underestimated).

    Geometry: SV4D sees the centre-cropped square of the working frame (side min(H, W)); its
    576x576 output is resized (area) to that square and placed at the centre of an (H, W) canvas;
    the strips outside the square were never seen and are set to no smoke (alpha 0).
    """
    height, width = working_size
    missing = [o for o in offsets if not any(abs(o - a) <= AZIMUTH_TOLERANCE_DEG for a in videos)]
    if missing:
        raise ValueError(f"import_sv4d: no SV4D video for azimuths {missing} deg (have {sorted(videos)})")
    if not 0.0 <= smoke_colour <= 1.0:
        raise ValueError(f"import_sv4d: smoke_colour = {smoke_colour}: expected in [0, 1]")
    chosen = [min(videos, key=lambda a: abs(a - o)) for o in offsets]
    lengths = {np.shape(videos[a])[0] for a in chosen}
    if len(lengths) != 1:
        raise ValueError(f"import_sv4d: clips of {sorted(lengths)} frames: expected one length for all views")
    side = min(height, width)
    top, left = (height - side) // 2, (width - side) // 2
    contrast = max(1.0 - smoke_colour, MIN_COLOUR_CONTRAST)
    views_a, views_r = [], []
    for a in chosen:
        frames = np.asarray(videos[a], np.float32)
        if frames.ndim != 4 or frames.shape[-1] != 3 or frames.shape[1] != frames.shape[2]:
            raise ValueError(f"import_sv4d: azimuth {a}: frames {frames.shape}: expected square (t, S, S, 3) RGB")
        opacity = np.clip((1.0 - to_gray(np.clip(frames, 0.0, 1.0))) / contrast, 0.0, 1.0)
        square = resize_stack(opacity, (side, side))
        canvas = np.zeros((len(frames), height, width), np.float32)
        canvas[:, top: top + side, left: left + side] = np.clip(square, 0.0, 1.0)
        views_a.append(canvas)
        views_r.append(smoke_colour * canvas)
    return np.stack(views_r, axis=1), np.stack(views_a, axis=1)


# ---------------------------------------------------------------------------------------------
# Ground-truth renderer
# ---------------------------------------------------------------------------------------------
def light_transmittance(density: np.ndarray, voxel: float, sigma_scale: float) -> np.ndarray:
    """Transmittance (X,Y,Z) from each cell centre straight up (+y, grid axis 1) out of the grid."""
    tau = np.asarray(density, np.float64)[:, ::-1, :] * (voxel * sigma_scale)
    above = np.cumsum(tau, axis=1) - 0.5 * tau
    return np.exp(-above)[:, ::-1, :]


def ray_box(origin: np.ndarray, dirs: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where the rays ``origin + t dirs`` (dirs (N,3)) enter and leave the box [lo, hi]: (near, far) (N,), near >= 0.

    A ray misses the box where ``far <= near``. Direction components below DIRECTION_FLOOR count as
    parallel to that slab.
    """
    safe = np.where(np.abs(dirs) < DIRECTION_FLOOR, DIRECTION_FLOOR, dirs)
    t_lo, t_hi = (lo - origin) / safe, (hi - origin) / safe
    return np.maximum(np.minimum(t_lo, t_hi).max(axis=1), 0.0), np.maximum(t_lo, t_hi).min(axis=1)


def sample_volume(volume: torch.Tensor, origin: np.ndarray, dirs: np.ndarray, t: np.ndarray, lo: np.ndarray,
                  voxel: float, span: np.ndarray) -> np.ndarray:
    """Trilinear samples (C,N,S) of ``volume`` (1,C,X,Y,Z) at ``origin + t dirs``, dirs (N,3), t (N,S) world units.

    Cell (i,j,k) of the volume sits at ``lo + (i,j,k) voxel`` (``lo``: the first cell's centre);
    ``span`` is the shape minus 1; zero outside the hull of the cell centres.
    """
    index = (origin + dirs[:, None, :] * t[..., None] - lo) / voxel
    grid = torch.from_numpy((2.0 * index / span - 1.0)[..., ::-1].astype(np.float32).copy())
    return F.grid_sample(volume, grid.reshape(1, -1, 1, 1, 3), mode="bilinear", padding_mode="zeros",
                         align_corners=True)[0, :, :, 0, 0].numpy().reshape(-1, *t.shape)


def render_density(density: np.ndarray, grid_lo: np.ndarray, voxel: float, sigma_scale: float,
                   c2w: np.ndarray, k: np.ndarray, height: int, width: int, step: float = 0.5,
                   light: float = SHADING_LIGHT, ambient: float = SHADING_AMBIENT) -> tuple[np.ndarray, np.ndarray]:
    """Emission-absorption ray marching of a density volume -> (smoke, alpha) (H,W) float32.

    density (X,Y,Z) >= 0, cell (i,j,k) centred at grid_lo + ((i,j,k) + 0.5) voxel (world units),
    extinction sigma = sigma_scale * density (1/world unit), trilinear between cell centres and
    zero outside their hull. Rays through pixel centres, samples every ``step`` voxels.
    Emission per unit optical depth = ambient + light * T_top(x), T_top the transmittance from x
    straight up out of the grid (a top light with self-shadowing); smoke = sum_k T_k (1 -
    exp(-tau_k)) e_k, alpha = 1 - exp(-sum_k tau_k).
    """
    density = np.maximum(np.asarray(density, np.float32), 0.0)
    if density.ndim != 3 or min(density.shape) < 2:
        raise ValueError(f"render_density: density {density.shape}: expected (X,Y,Z) with >= 2 cells per axis")
    c2w = np.asarray(c2w, np.float64)
    shape = np.array(density.shape, np.float64)
    lo = np.asarray(grid_lo, np.float64) + 0.5 * voxel
    hi = lo + (shape - 1.0) * voxel
    dirs = camera_rays_gl(c2w, np.asarray(k, np.float64), pixel_centres(height, width))
    origin = c2w[:3, 3]
    near, far = ray_box(origin, dirs, lo, hi)
    hit = np.flatnonzero(far > near)
    smoke = np.zeros(height * width, np.float32)
    alpha = np.zeros(height * width, np.float32)
    if hit.size == 0:
        return smoke.reshape(height, width), alpha.reshape(height, width)
    dt = step * voxel
    samples = int(np.ceil((far[hit] - near[hit]).max() / dt))
    shade = light_transmittance(density, voxel, sigma_scale).astype(np.float32)
    volume = torch.from_numpy(np.stack([density, shade]))[None]
    span = shape - 1.0  # >= 1; grid_sample's [-1, 1] spans the cell centres
    chunk = max(1, MARCH_CHUNK // samples)
    for start in range(0, hit.size, chunk):
        rays = hit[start: start + chunk]
        t = near[rays, None] + (np.arange(samples) + 0.5) * dt
        inside = t < far[rays, None]
        values = sample_volume(volume, origin, dirs[rays], t, lo, voxel, span)
        tau = np.where(inside, values[0], 0.0) * (sigma_scale * dt)
        before = np.cumsum(tau, axis=1) - tau
        emission = ambient + light * values[1]
        smoke[rays] = (np.exp(-before) * -np.expm1(-tau) * emission).sum(axis=1)
        alpha[rays] = -np.expm1(-tau.sum(axis=1))
    return np.clip(smoke, 0.0, 1.0).reshape(height, width), np.clip(alpha, 0.0, 1.0).reshape(height, width)


def fit_shading(key: np.ndarray, alpha: np.ndarray, smoke: np.ndarray) -> tuple[float, float]:
    """Least-squares (light, ambient) of render_density's shading against observed ``smoke``.

    key: render_density(..., light=1, ambient=0)[0]; alpha: its opacity (the ambient-only image);
    smoke: the target radiance; any equal shapes. smoke ~ light * key + ambient * alpha.
    """
    design = np.stack([np.ravel(key), np.ravel(alpha)], axis=1).astype(np.float64)
    coef, *_ = np.linalg.lstsq(design, np.ravel(smoke).astype(np.float64), rcond=None)
    return float(coef[0]), float(coef[1])


# ---------------------------------------------------------------------------------------------
# Scores and preview
# ---------------------------------------------------------------------------------------------
def view_scores(images: np.ndarray, alpha: np.ndarray, true_images: np.ndarray, true_alpha: np.ndarray,
                offsets: tuple[float, ...]) -> dict[str, dict[str, float]]:
    """PSNR (dB, peak 1) and SSIM per offset of views (T,V,H,W) against the truth (T,V,H,W).

    Returns {f"{offset:g}": {"smoke_psnr", "smoke_ssim", "alpha_psnr", "alpha_ssim"}}.
    """
    out = {}
    for i, offset in enumerate(offsets):
        out[f"{offset:g}"] = {
            "smoke_psnr": psnr(images[:, i], true_images[:, i]),
            "smoke_ssim": ssim(images[:, i], true_images[:, i]),
            "alpha_psnr": psnr(alpha[:, i], true_alpha[:, i]),
            "alpha_ssim": ssim(alpha[:, i], true_alpha[:, i]),
        }
    return out


def contact_sheet(images: np.ndarray, smoke: np.ndarray, frames: int = 6) -> np.ndarray:
    """Preview (h, w) float32 in [0,1]: rows = up to ``frames`` frames spread over T, columns =
    the input smoke (T,H,W) then each view of images (T,V,H,W)."""
    index = pick_frames(len(smoke), frames)
    rows = [np.concatenate([smoke[t], *images[t]], axis=1) for t in index]
    return np.clip(np.nan_to_num(np.concatenate(rows, axis=0).astype(np.float32)), 0.0, 1.0)
