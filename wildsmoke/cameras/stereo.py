"""Dense depth of the background from a video and its cameras: multi-view plane-sweep stereo.

The built-in cameras (:func:`wildsmoke.cameras.sfm.builtin`) come without DUSt3R's per-pixel
depth; :func:`plane_sweep_depth` measures it from the frames themselves. For each reference
frame ``t``:

1. ``planes`` fronto-parallel planes, evenly spaced in inverse depth between ``near`` and
   ``far`` (multiples of the scene distance, :func:`scene_distance`), warp each source frame
   ``t + o`` (``o`` in ``offsets``, inside the clip) into ``t`` (the plane's homography, applied
   as a per-pixel reprojection and ``grid_sample``).
2. Cost per source and plane: ``1 - ZNCC`` of the grey images over a ``window`` x ``window``
   box (invariant to the gain and offset a light haze or the exposure adds). A window with
   any smoke (soft mask > ``mask_threshold``, dilated by ``mask_dilate_px``), any pixel off
   the source image, or less contrast than ``TEXTURE_VARIANCE_FLOOR`` gives no cost.
3. The costs of the best ``best_fraction`` of the sources that give one are averaged (a
   source that sees an occluder, or the smoke's unmasked haze, there is outvoted); fewer
   than ``min_views`` sources: no cost.
4. Winner-take-all over the planes, refined by the parabola through the best plane and its
   two neighbours (in inverse depth). A winner on the first or last plane is rejected.
5. Confidence: the peak ratio ``1 - c1 / c2`` of the best cost ``c1`` and the best cost more
   than ``PEAK_EXCLUSION_PLANES`` planes away ``c2``; depth is kept where the best cost is
   below ``max_cost`` and the confidence above ``min_confidence``.
6. Multi-view geometric consistency: each kept pixel is lifted by its depth, projected into
   the neighbours, lifted again by their depth and projected back; it agrees with a neighbour
   when the round trip lands within ``consistency_px`` and its depth within
   ``consistency_depth`` (relative); pixels agreeing with fewer than ``min_consistent``
   neighbours are dropped. The returned confidence is the peak ratio times the share of the
   checked neighbours that agree.

Depth is NaN under the smoke (the dilated mask): the reveal and the mask completion
(:func:`wildsmoke.clean.reveal.reveal_by_depth`) read depth only at clean pixels, and build the
background's depth behind the smoke themselves by z-buffering the neighbours' clean pixels.

Cameras: ``c2w (T,4,4)`` OpenGL camera-to-world, ``K (T,3,3)`` px, pixel ``(j, i)`` covering
``[j, j+1) x [i, i+1)`` (:mod:`wildsmoke.core.geometry`); depth is the distance along the view
axis (``-z`` of the OpenGL camera), in the cameras' world units. Pure torch / numpy, no file I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from wildsmoke.core.geometry import MIN_DEPTH, MIN_FOCAL_PX, closest_point_to_rays
from wildsmoke.settings import check_settings, setting

# Floor of a window's grey variance (grey in [0, 1]; std 0.01, about 2.5 grey levels, below a
# compressed video's noise): flatter windows have no texture to match and give no cost, and
# ZNCC's denominator never reaches 0.
TEXTURE_VARIANCE_FLOOR = 1e-4
# A window counts as wholly on the source image (or wholly smoke-free) when the box mean of the
# in-image (smoke-free) indicator is above 1 minus this (bilinear weights sum to 1 up to round-off).
WINDOW_FULL_TOLERANCE = 1e-3
# Largest cost: 1 - ZNCC lies in [0, 2].
MAX_NCC_COST = 2.0
# Floor added to both costs of the peak ratio: a perfect match (c1 = 0) beside another keeps
# a ratio of 1 (confidence 0) instead of 0/0.
PEAK_RATIO_FLOOR = 1e-3
# The second-best cost of the peak ratio is looked for this many planes or more away from the
# best: its immediate neighbours belong to the same minimum.
PEAK_EXCLUSION_PLANES = 2
# Floor of the parabola's curvature (cost per plane^2) in the sub-plane refinement: a flatter
# parabola has no well-defined vertex, and the best plane itself is kept.
PARABOLA_CURVATURE_FLOOR = 1e-6
# A source whose camera centre is nearer the reference's than this fraction of the scene
# distance has no baseline (every plane warps it alike): it is not used.
MIN_BASELINE_FRACTION = 1e-3
# Floor of the scene distance (world units) before near and far are taken as multiples of it.
MIN_SCENE_DISTANCE = 1e-6


@dataclass(frozen=True)
class StereoConfig:
    """Settings of the plane-sweep stereo (module docs).

    The functions here call it ``stereo``, not ``config``: in wildsmoke/cameras/ ``config`` is the
    CameraConfig whose reads tests/test_cameras.py follows by that name.
    """

    offsets: tuple[int, ...] = setting(
        (-12, -6, -3, 3, 6, 12), "source frames, as offsets from the reference frame (those inside the clip)", min_items=1
    )
    # 64: as near the truth as 96 on scenes made for it at 0.6x the time (bench/results/stereo_planes.md)
    planes: int = setting(64, "depth planes, evenly spaced in inverse depth", minimum=3, maximum=1024)
    near: float = setting(
        0.3, "nearest plane, x the scene distance (cameras to the point their view axes meet)", exclusive_minimum=0
    )
    far: float = setting(12.0, "farthest plane, x the scene distance; > near", exclusive_minimum=0)
    window: int = setting(7, "ZNCC window side (odd)", unit="px", minimum=3, maximum=31)
    best_fraction: float = setting(0.5, "average the costs of this best share of the sources", exclusive_minimum=0, maximum=1)
    min_views: int = setting(2, "fewest sources with a cost for a plane to count", minimum=1)
    mask_threshold: float = setting(0.5, "a soft mask above this is smoke", exclusive_minimum=0, exclusive_maximum=1)
    mask_dilate_px: int = setting(2, "smoke mask dilation before it is excluded", unit="px", minimum=0, maximum=64)
    max_cost: float = setting(0.5, "keep depth where the best cost (1 - ZNCC) is below this", exclusive_minimum=0, maximum=2)
    min_confidence: float = setting(
        0.05, "keep depth where the peak-ratio confidence is above this", minimum=0, exclusive_maximum=1
    )
    consistency_px: float = setting(
        1.0, "round-trip reprojection tolerance of the consistency check", unit="px", exclusive_minimum=0
    )
    consistency_depth: float = setting(0.03, "relative depth tolerance of the consistency check", exclusive_minimum=0)
    min_consistent: int = setting(2, "fewest agreeing neighbours to keep a pixel; 0 = no check", minimum=0)

    def __post_init__(self):
        check_settings(self)
        if self.far <= self.near:
            raise ValueError(f"StereoConfig.far = {self.far} must be > near = {self.near}")
        if self.window % 2 == 0:
            raise ValueError(f"StereoConfig.window = {self.window} must be odd")
        if 0 in self.offsets:
            raise ValueError(f"StereoConfig.offsets = {self.offsets}: 0 is the reference frame itself")


def _gl_to_cv(c2w: np.ndarray) -> np.ndarray:
    """OpenGL camera-to-world (T,4,4) -> OpenCV (x right, y down, looks along +z): depth is +z."""
    return np.asarray(c2w, np.float64) @ np.diag([1.0, -1.0, -1.0, 1.0])


def scene_distance(c2w: np.ndarray) -> float:
    """Median distance (world units) from the camera centres to the point their view axes pass nearest.

    Cameras whose axes are (nearly) parallel (a pan, a static camera) meet nowhere: the world
    origin stands in (every backend centres the world on the smoke). Raises ValueError when
    that distance is not above MIN_SCENE_DISTANCE.
    """
    c2w = np.asarray(c2w, np.float64)
    centres = c2w[:, :3, 3]
    axes = -c2w[:, :3, 2]
    point, _ = closest_point_to_rays(centres, axes) if len(c2w) > 1 else (None, 0.0)
    if point is not None and np.all(((point - centres) * axes).sum(1) > 0):  # in front of every camera
        distance = float(np.median(np.linalg.norm(centres - point, axis=1)))
    else:
        distance = float(np.median(np.linalg.norm(centres, axis=1)))
    if not distance > MIN_SCENE_DISTANCE:
        raise ValueError(f"plane_sweep_depth: scene distance {distance:g} <= {MIN_SCENE_DISTANCE}: give depth_range explicitly")
    return distance


def _box(x: torch.Tensor, window: int) -> torch.Tensor:
    """Box mean of (N,C,H,W) over window x window, the image border replicated.

    Separable running sums (cumulative sums differenced), O(1) a pixel whatever the window:
    avg_pool2d is several times slower on the CPU. Float32 sums of at most W + window values
    in [0, 1] lose nothing a 1e-4 variance floor would notice.
    """
    r = window // 2
    x = F.pad(x, (r + 1, r, 0, 0), mode="replicate")
    x = torch.cumsum(x, -1)
    x = x[..., window:] - x[..., :-window]
    x = F.pad(x, (0, 0, r + 1, r), mode="replicate")
    x = torch.cumsum(x, -2)
    return (x[..., window:, :] - x[..., :-window, :]) / float(window * window)


def _smoke(masks: np.ndarray | None, shape: tuple[int, int, int], stereo: StereoConfig) -> torch.Tensor:
    """(T,1,H,W) float 1 where a pixel is smoke (mask > threshold, dilated), else 0."""
    if masks is None:
        return torch.zeros((shape[0], 1) + shape[1:])
    smoke = (torch.as_tensor(np.asarray(masks), dtype=torch.float32) > stereo.mask_threshold).float()[:, None]
    if stereo.mask_dilate_px:
        r = stereo.mask_dilate_px
        smoke = F.max_pool2d(smoke, 2 * r + 1, stride=1, padding=r)
    return smoke


def _sweep_grids(
    cv_ref: np.ndarray, k_ref: np.ndarray, cv_src: np.ndarray, k_src: np.ndarray, inv_depths: np.ndarray, height: int, width: int
) -> torch.Tensor:
    """grid_sample grids (D,H,W,2) taking each reference pixel on each plane z = 1/inv_depth to the source.

    A point behind the source camera gets coordinates far off the image (no cost there).
    """
    j, i = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    pix = np.stack([j.ravel(), i.ravel(), np.ones(j.size)], 0)  # (3, HW)
    rays = np.linalg.inv(k_ref) @ pix  # camera-space directions with z = 1
    w2c_src = np.linalg.inv(cv_src)
    rel = w2c_src @ cv_ref  # reference camera -> source camera
    a = k_src @ rel[:3, :3] @ rays  # (3, HW): the point at unit depth
    b = k_src @ rel[:3, 3]  # (3,)
    a_t, b_t = torch.as_tensor(a, dtype=torch.float32), torch.as_tensor(b, dtype=torch.float32)
    depth = torch.as_tensor(1.0 / inv_depths, dtype=torch.float32)  # inv_depths > 0 by construction
    proj = depth[:, None, None] * a_t[None] + b_t[None, :, None]  # (D, 3, HW)
    z = proj[:, 2]
    front = z > MIN_DEPTH
    z = torch.where(front, z, torch.ones_like(z))
    u = torch.where(front, proj[:, 0] / z, torch.full_like(z, -1e6))
    v = torch.where(front, proj[:, 1] / z, torch.full_like(z, -1e6))
    grid = torch.stack([2.0 * u / width - 1.0, 2.0 * v / height - 1.0], -1)  # align_corners=False
    return grid.reshape(len(inv_depths), height, width, 2)


def _source_costs(
    grey: torch.Tensor, smoke: torch.Tensor, t: int, sources: list[int], cv: np.ndarray, k: np.ndarray, inv_depths, stereo
) -> torch.Tensor:
    """Cost volume (S,D,H,W) of the reference frame t against each source: 1 - ZNCC, inf where none."""
    _, _, height, width = grey.shape
    win = stereo.window
    ref = grey[t : t + 1]
    mu_r = _box(ref, win)
    var_r = _box(ref * ref, win) - mu_r * mu_r
    ref_ok = (var_r > TEXTURE_VARIANCE_FLOOR) & (_box(smoke[t : t + 1], win) < WINDOW_FULL_TOLERANCE)
    costs = []
    for s in sources:
        grid = _sweep_grids(cv[t], k[t], cv[s], k[s], inv_depths, height, width)
        stack = torch.cat([grey[s : s + 1], smoke[s : s + 1], torch.ones_like(grey[s : s + 1])], 1)
        warped = F.grid_sample(stack.expand(len(inv_depths), -1, -1, -1), grid, align_corners=False, padding_mode="zeros")
        src = warped[:, :1]
        boxed = _box(torch.cat([src, src * src, src * ref, warped[:, 1:3]], 1), win)
        mu_s = boxed[:, :1]
        var_s = boxed[:, 1:2] - mu_s * mu_s
        cov = boxed[:, 2:3] - mu_s * mu_r
        ok = ref_ok & (var_s > TEXTURE_VARIANCE_FLOOR)
        ok &= (boxed[:, 3:4] < WINDOW_FULL_TOLERANCE) & (boxed[:, 4:5] > 1.0 - WINDOW_FULL_TOLERANCE)
        denom = torch.sqrt(var_r.clamp_min(TEXTURE_VARIANCE_FLOOR) * var_s.clamp_min(TEXTURE_VARIANCE_FLOOR))
        cost = (1.0 - cov / denom).clamp(0.0, MAX_NCC_COST)
        costs.append(torch.where(ok, cost, torch.full_like(cost, math.inf))[:, 0])
    return torch.stack(costs)


def _aggregate(costs: torch.Tensor, stereo: StereoConfig) -> torch.Tensor:
    """(D,H,W): mean of the best ``best_fraction`` of the finite source costs (S,D,H,W); inf below min_views."""
    ordered, _ = torch.sort(costs, dim=0)
    finite = torch.isfinite(ordered)
    n_valid = finite.sum(0)
    keep = torch.clamp(torch.ceil(n_valid.float() * stereo.best_fraction).long(), min=1)
    summed = torch.cumsum(torch.where(finite, ordered, torch.zeros_like(ordered)), 0)
    mean = torch.gather(summed, 0, (keep - 1)[None])[0] / keep.float()
    return torch.where(n_valid >= stereo.min_views, mean, torch.full_like(mean, math.inf))


def _winner(cost: torch.Tensor, inv_depths: np.ndarray) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Winner-take-all with parabola refinement: (inverse depth (H,W), best cost, peak-ratio confidence)."""
    n_planes = cost.shape[0]
    best, index = cost.min(0)
    planes = torch.arange(n_planes)[:, None, None]
    far_from_best = (planes - index[None]).abs() > PEAK_EXCLUSION_PLANES
    second = torch.where(far_from_best, cost, torch.full_like(cost, math.inf)).min(0).values
    second = second.clamp(max=MAX_NCC_COST)  # no other finite cost: compare with the worst one
    confidence = (1.0 - (best + PEAK_RATIO_FLOOR) / (second + PEAK_RATIO_FLOOR)).clamp(0.0, 1.0)
    lo = torch.gather(cost, 0, (index - 1).clamp(min=0)[None])[0]
    hi = torch.gather(cost, 0, (index + 1).clamp(max=n_planes - 1)[None])[0]
    curvature = lo - 2.0 * best + hi
    interior = (index > 0) & (index < n_planes - 1) & torch.isfinite(lo) & torch.isfinite(hi)
    good = interior & (curvature > PARABOLA_CURVATURE_FLOOR)
    shift = torch.where(good, 0.5 * (lo - hi) / curvature.clamp_min(PARABOLA_CURVATURE_FLOOR), torch.zeros_like(best))
    step = float(inv_depths[1] - inv_depths[0])
    inverse = float(inv_depths[0]) + (index.float() + shift.clamp(-0.5, 0.5)) * step
    usable = interior & torch.isfinite(best)
    return torch.where(usable, inverse, torch.full_like(inverse, math.nan)), best, torch.where(usable, confidence, 0.0)


def _consistency(depth: torch.Tensor, cv: np.ndarray, k: np.ndarray, t: int, sources: list[int], stereo) -> tuple:
    """(agreeing count (H,W), checked count (H,W)) of frame t's depth against its sources' depth."""
    height, width = depth.shape[1:]
    j, i = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    pix = torch.as_tensor(np.stack([j.ravel(), i.ravel(), np.ones(j.size)], 0), dtype=torch.float32)
    d_t = depth[t].reshape(-1)
    known = torch.isfinite(d_t)
    cam_t = torch.as_tensor(np.linalg.inv(k[t]), dtype=torch.float32) @ pix * torch.nan_to_num(d_t)[None]
    agree = torch.zeros(height * width)
    checked = torch.zeros(height * width)
    for s in sources:
        rel = torch.as_tensor(np.linalg.inv(cv[s]) @ cv[t], dtype=torch.float32)
        proj = torch.as_tensor(k[s], dtype=torch.float32) @ (rel[:3, :3] @ cam_t + rel[:3, 3:])
        z = proj[2]
        front = known & (z > MIN_DEPTH)
        z_safe = torch.where(front, z, torch.ones_like(z))
        u, v = proj[0] / z_safe, proj[1] / z_safe
        col, row = torch.floor(u).long(), torch.floor(v).long()
        inside = front & (col >= 0) & (col < width) & (row >= 0) & (row < height)
        d_s = depth[s].reshape(-1)[torch.where(inside, row * width + col, torch.zeros_like(col))]
        seen = inside & torch.isfinite(d_s)
        back_pix = torch.stack([u, v, torch.ones_like(u)], 0)  # lifted where it landed, by its pixel's depth
        cam_s = torch.as_tensor(np.linalg.inv(k[s]), dtype=torch.float32) @ back_pix * torch.nan_to_num(d_s)[None]
        inv_rel = torch.linalg.inv(rel)
        back = torch.as_tensor(k[t], dtype=torch.float32) @ (inv_rel[:3, :3] @ cam_s + inv_rel[:3, 3:])
        zb = back[2]
        ok_b = seen & (zb > MIN_DEPTH)
        zb_safe = torch.where(ok_b, zb, torch.ones_like(zb))
        err = torch.hypot(back[0] / zb_safe - pix[0], back[1] / zb_safe - pix[1])
        rel_depth = (zb - d_t).abs() / torch.nan_to_num(d_t, nan=1.0).clamp_min(MIN_DEPTH)
        checked += inside.float()
        agree += (ok_b & (err < stereo.consistency_px) & (rel_depth < stereo.consistency_depth)).float()
    return agree.reshape(height, width), checked.reshape(height, width)


def plane_sweep_depth(
    frames: np.ndarray,
    c2w: np.ndarray,
    k: np.ndarray,
    masks: np.ndarray | None = None,
    stereo: StereoConfig = StereoConfig(),
    depth_range: tuple[float, float] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Depth (T,H,W) float32 (NaN where not confident) and confidence (T,H,W) float32 in [0, 1] (module docs).

    frames (T,H,W,3) float RGB in [0, 1]; c2w (T,4,4) OpenGL camera-to-world; k (T,3,3) or (3,3)
    px; masks (T,H,W) soft smoke masks in [0, 1] or None; depth_range (near, far) world units,
    default ``stereo.near``, ``stereo.far`` x :func:`scene_distance`. A clip of one frame, or
    sources without baseline, give no depth (all NaN, confidence 0): nothing to triangulate.
    """
    frames = np.asarray(frames)
    if frames.ndim != 4 or frames.shape[-1] != 3:
        raise ValueError(f"plane_sweep_depth: frames must be (T,H,W,3), got {frames.shape}")
    n_frames, height, width = frames.shape[:3]
    c2w = np.asarray(c2w, np.float64)
    k = np.asarray(k, np.float64)
    if k.shape == (3, 3):
        k = np.broadcast_to(k, (n_frames, 3, 3))
    if c2w.shape != (n_frames, 4, 4) or k.shape != (n_frames, 3, 3):
        raise ValueError(f"plane_sweep_depth: c2w {c2w.shape}, K {k.shape}: expected ({n_frames},4,4), ({n_frames},3,3)")
    if masks is not None and np.shape(masks) != (n_frames, height, width):
        raise ValueError(f"plane_sweep_depth: masks {np.shape(masks)} do not match frames {frames.shape[:3]}")
    if not (np.all(np.isfinite(c2w)) and np.all(np.isfinite(k))) or np.any(k[:, [0, 1], [0, 1]] <= MIN_FOCAL_PX):
        raise ValueError("plane_sweep_depth: cameras must be finite with positive focals")
    depth = np.full((n_frames, height, width), np.nan, np.float32)
    confidence = np.zeros((n_frames, height, width), np.float32)
    if n_frames < 2:
        return depth, confidence
    distance = scene_distance(c2w) if depth_range is None else None
    near, far = (stereo.near * distance, stereo.far * distance) if depth_range is None else map(float, depth_range)
    if not 0 < near < far:
        raise ValueError(f"plane_sweep_depth: depth_range ({near}, {far}) must satisfy 0 < near < far")
    inv_depths = np.linspace(1.0 / far, 1.0 / near, stereo.planes)
    cv = _gl_to_cv(c2w)
    grey_np = np.asarray(frames, np.float32) @ np.array([0.299, 0.587, 0.114], np.float32)
    grey = torch.as_tensor(grey_np)[:, None]
    smoke = _smoke(masks, (n_frames, height, width), stereo)
    scale = distance if distance is not None else far
    neighbours = []
    raw = torch.full((n_frames, height, width), math.nan)
    peak = torch.zeros((n_frames, height, width))
    for t in range(n_frames):
        sources = [
            t + o
            for o in stereo.offsets
            if 0 <= t + o < n_frames and np.linalg.norm(c2w[t + o, :3, 3] - c2w[t, :3, 3]) > MIN_BASELINE_FRACTION * scale
        ]
        neighbours.append(sources)
        if len(sources) < stereo.min_views:
            continue
        with torch.no_grad():
            cost = _aggregate(_source_costs(grey, smoke, t, sources, cv, k, inv_depths, stereo), stereo)
            inverse, best, conf = _winner(cost, inv_depths)
        keep = (best < stereo.max_cost) & (conf > stereo.min_confidence) & torch.isfinite(inverse)
        raw[t] = torch.where(keep, 1.0 / inverse.clamp_min(float(inv_depths[0])), math.nan)
        peak[t] = torch.where(keep, conf, 0.0)
    for t in range(n_frames):
        if stereo.min_consistent and neighbours[t]:
            agree, checked = _consistency(raw, cv, k, t, neighbours[t], stereo)
            keep = torch.isfinite(raw[t]) & (agree >= stereo.min_consistent)
            share = agree / checked.clamp_min(1.0)
        else:
            keep, share = torch.isfinite(raw[t]), torch.ones((height, width))
        depth[t] = torch.where(keep, raw[t], math.nan).numpy()
        confidence[t] = torch.where(keep, peak[t] * share, 0.0).numpy()
    return depth, confidence
