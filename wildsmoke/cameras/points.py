"""Initial smoke points from masks and cameras, for backends without a pointmap (transforms, builtin).

The smoke's axis is triangulated from the masks' chords; each silhouette is filled at the
depth of that axis (or of a vertical plane through it), then the points the other views'
masks do not see are voted out. Pure numpy / OpenCV.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from wildsmoke.cameras.model import CameraConfig
from wildsmoke.core.geometry import (
    MIN_COUNT,
    MIN_DEPTH,
    MIN_FOCAL_PX,
    NORM_FLOOR,
    camera_rays_gl,
    closest_point_to_rays,
    lift_gl,
    pixel_indices,
    project_gl,
    unit,
    view_rays,
)

# Rays whose direction per unit depth has a component along a vertical plane's normal below
# this (more than ~89 deg from facing it) do not meet the plane at a usable depth.
FACING_FLOOR = 1e-2


# ---------------------------------------------------------------------------------------------
# Masks and single-view points
# ---------------------------------------------------------------------------------------------
def resize_masks(masks: np.ndarray, height: int, width: int) -> np.ndarray:
    """(T,h,w) soft masks -> (T,height,width) float32 (area when shrinking, bilinear else)."""
    masks = np.asarray(masks, np.float32)
    if masks.shape[1:] == (height, width):
        return masks
    interp = cv2.INTER_AREA if height < masks.shape[1] else cv2.INTER_LINEAR
    return np.stack([cv2.resize(m, (width, height), interpolation=interp) for m in masks])


def scene_centre_depth(c2w: np.ndarray, config: CameraConfig, world_origin_hint: bool = False) -> tuple[float, str]:
    """Depth (source units) of the scene centre in front of camera 0 (OpenGL c2w (T,4,4)).

    ``config.single_view_depth`` when > 0; else where the principal axes pass closest to each
    other, if they are not parallel and that point is in front; else (``world_origin_hint``:
    a calibrated NeRF-style world, centred on the scene) the world origin's depth; else 1.
    """
    if config.single_view_depth > 0:
        return float(config.single_view_depth), "configured single-view depth"
    centres, axes = c2w[:, :3, 3], -c2w[:, :3, 2]
    point, _ = closest_point_to_rays(centres, axes)
    if point is not None:
        depth = float(np.dot(point - centres[0], axes[0]))
        if depth > MIN_DEPTH:
            return depth, "depth where the principal axes meet"
    if world_origin_hint:
        depth = float(np.dot(-centres[0], axes[0]))
        if depth > MIN_DEPTH:
            return depth, "depth of the world origin"
    return 1.0, "unit depth (no depth cue)"


def vertical_plane_depths(c2w: np.ndarray, k: np.ndarray, uv: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Depths (N,) along one OpenGL camera's view axis where the rays through pixels ``uv`` (N,2)
    meet the vertical plane (world +y in it) through world ``point`` (3,) that faces the camera.

    Smoke rises: a plume is closer to a vertical sheet than to one square to a pitched camera's
    axis. Where there is no such depth (a camera looking straight up or down, a ray within
    ~1 deg of the plane, or a meeting behind the camera) the depth is ``point``'s own.
    """
    axis = -c2w[:3, 2]
    point_depth = max(float(np.dot(np.asarray(point, np.float64) - c2w[:3, 3], axis)), MIN_DEPTH)
    normal = np.array([axis[0], 0.0, axis[2]])
    length = float(np.linalg.norm(normal))
    if length < NORM_FLOOR:
        return np.full(len(uv), point_depth)
    normal /= length
    facing = (view_rays(k, uv) @ c2w[:3, :3].T) @ normal  # n . (world direction per unit depth)
    ok = facing > FACING_FLOOR
    depth = float(normal @ (point - c2w[:3, 3])) / np.where(ok, facing, 1.0)
    return np.where(ok & (depth > MIN_DEPTH), depth, point_depth)


def vertical_axis_depths(c2w: np.ndarray, k: np.ndarray, height: int, depth: float) -> np.ndarray:
    """Per image row (H,), the depth of a vertical line that crosses the principal axis at ``depth``,
    seen through the row's principal column (:func:`vertical_plane_depths`)."""
    uv = np.stack([np.full(height, k[0, 2]), np.arange(height) + 0.5], axis=1)
    return vertical_plane_depths(c2w, k, uv, c2w[:3, 3] - depth * c2w[:3, 2])


def silhouette_points(
    mask: np.ndarray, c2w: np.ndarray, k: np.ndarray, row_depth: np.ndarray, config: CameraConfig
) -> np.ndarray:
    """Points (N,3) filling a silhouette (H,W) bool seen by one OpenGL camera.

    Each mask row is taken as the section of a body of revolution about a vertical axis whose
    depth (along the principal axis) at that row is ``row_depth`` (H,): a pixel at offset x
    from the row's chord centre, in a chord of half-width r, spans depths
    ``depth +- sqrt(r^2 - x^2)`` (world units at that depth), sampled at 5 layers. Only the
    inner ``silhouette_shrink`` of each chord is used: a silhouette's rim is faint smoke.
    """
    ys, xs = np.nonzero(mask)
    if len(ys) == 0:
        return np.zeros((0, 3))
    step = max(1, int(math.sqrt(len(ys) / 4000.0)))
    pts = []
    fx = max(k[0, 0], MIN_FOCAL_PX)
    shrink = config.silhouette_shrink
    for row in np.unique(ys)[::step]:
        cols = xs[ys == row]
        centre, half = 0.5 * (cols.min() + cols.max() + 1), 0.5 * (cols.max() + 1 - cols.min())
        offs = cols + 0.5 - centre
        cols = cols[(np.abs(offs) <= shrink * half) & (cols % step == 0)]
        if len(cols) == 0 or not np.isfinite(row_depth[row]) or row_depth[row] <= MIN_DEPTH:
            continue
        depth = float(row_depth[row])
        uv = np.stack([cols + 0.5, np.full(len(cols), row + 0.5)], axis=1)
        r = shrink * half * depth / fx
        x = (cols + 0.5 - centre) * depth / fx
        thick = np.sqrt(np.maximum(r**2 - x**2, 0.0))
        for f in np.linspace(-1.0, 1.0, 5):
            pts.append(lift_gl(uv, np.maximum(depth + f * thick, MIN_DEPTH), c2w, k))
    return np.concatenate(pts) if pts else np.zeros((0, 3))


def _chords(smoke: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per view and row, the centre (px, pixel-corner convention) of the smoke chord, NaN where
    the row is empty: (centres (T,H), has (T,H) bool)."""
    width = smoke.shape[2]
    has = smoke.any(axis=2)
    cols = np.arange(width)
    lo = np.where(smoke, cols, width).min(axis=2)
    hi = np.where(smoke, cols, -1).max(axis=2)
    return np.where(has, 0.5 * (lo + hi + 1), np.nan), has


def axis_depths(c2w: np.ndarray, k: np.ndarray, smoke: np.ndarray, ref: int, views: np.ndarray) -> np.ndarray:
    """Depth (H,) in front of camera ``ref`` of the smoke's vertical axis at each row of its mask.

    For a row, the rays through the chord centres of the same height in the other ``views``
    (found by projecting the current estimate; first guess: the same row index) are
    intersected in the least-squares sense; twice. NaN where the rays are (nearly) parallel or
    fewer than two views see that height. Cameras OpenGL (T,4,4), (T,3,3); smoke (T,H,W) bool.
    """
    height = smoke.shape[1]
    centres, has = _chords(smoke)
    out = np.full(height, np.nan)
    axis = -c2w[ref, :3, 2]
    for row in np.nonzero(has[ref])[0]:
        rows = np.full(len(views), row)
        point = None
        for _ in range(2):
            ok = (rows >= 0) & (rows < height)
            ok[ok] &= has[views[ok], rows[ok]]
            if ok.sum() < 2:
                point = None
                break
            vs, rs = views[ok], rows[ok]
            uv = np.stack([centres[vs, rs], rs + 0.5], axis=1)
            dirs = np.stack([camera_rays_gl(c2w[v], k[v], uv[i : i + 1])[0] for i, v in enumerate(vs)])
            point, _ = closest_point_to_rays(c2w[vs, :3, 3], dirs)
            if point is None:
                break
            rows = np.array([int(np.floor(project_gl(point[None], c2w[v], k[v])[0][0, 1])) for v in views])
        if point is not None:
            depth = float(np.dot(point - c2w[ref, :3, 3], axis))
            if depth > MIN_DEPTH:
                out[row] = depth
    return out


def multiview_vote(points: np.ndarray, c2w: np.ndarray, k: np.ndarray, smoke: np.ndarray, dilate_px: int) -> np.ndarray:
    """Fraction (N,) of the views that see each point (N,3) (in front, inside the image) in
    which it projects inside the smoke mask (T,H,W) bool dilated by ``dilate_px``; points no
    view sees get 0. Cameras: OpenGL c2w (T,4,4), K (T,3,3) in px of the masks."""
    height, width = smoke.shape[1:]
    seen = np.zeros(len(points), np.int32)
    inside = np.zeros(len(points), np.int32)
    kernel = np.ones((2 * dilate_px + 1, 2 * dilate_px + 1), np.uint8)
    for t in range(len(smoke)):
        m = cv2.dilate(smoke[t].astype(np.uint8), kernel) > 0 if dilate_px > 0 else smoke[t]
        index, _, ok = pixel_indices(points, c2w[t], k[t], height, width)
        seen += ok
        inside[ok] += m.ravel()[index[ok]]
    return inside / np.maximum(seen, MIN_COUNT)


def consistent_points(
    points: np.ndarray, c2w: np.ndarray, k: np.ndarray, smoke: np.ndarray, config: CameraConfig, notes: list[str]
) -> np.ndarray:
    """Keep the points (N,3) that the other views' masks confirm (``consistency_vote``),
    relaxing the vote while fewer than ``min_points`` remain."""
    if config.consistency_vote <= 0 or len(points) == 0:
        return points
    dil = int(round(config.consistency_dilate * max(smoke.shape[1:])))
    frac = multiview_vote(points, c2w, k, smoke, dil)
    for vote in (config.consistency_vote, 0.8, 0.7, 0.6, 0.5):
        if vote > config.consistency_vote:
            continue
        keep = frac >= vote - 1e-9
        if keep.sum() >= config.min_points:
            notes.append(f"multi-view mask check (vote {vote:.2f}) kept {int(keep.sum())} of {len(points)} points")
            return points[keep]
    notes.append("multi-view mask check: too few points agree; check skipped")
    return points


def blob_points(centre: np.ndarray, radius: float, config: CameraConfig) -> np.ndarray:
    """``target_points`` points (N,3) uniformly in a ball (last-resort fallback)."""
    rng = np.random.default_rng(config.seed)
    d = unit(rng.normal(size=(config.target_points, 3)))
    r = radius * np.cbrt(rng.uniform(size=(config.target_points, 1)))
    return centre + d * r


# ---------------------------------------------------------------------------------------------
# Backend 2: calibrated NeRF-style cameras
# ---------------------------------------------------------------------------------------------
def points_from_views(
    c2w: np.ndarray, k: np.ndarray, smoke: np.ndarray, config: CameraConfig, world_origin_hint: bool
) -> tuple[np.ndarray, list[str]]:
    """Smoke points (N,3) from masks (T,H,W) bool and known OpenGL cameras.

    The reference view is the first frame with smoke (within ``point_frames``). When the
    cameras move, the depth of the smoke's axis at each of its rows is triangulated from the
    chord centres of the masks in up to ``axis_views`` frames (:func:`axis_depths`; rows that
    fail are interpolated, then median-filtered); else (single view) the rows' depths are those of
    a vertical axis through the scene centre (:func:`vertical_axis_depths`,
    :func:`scene_centre_depth`). The silhouette is then filled as a body of revolution
    (:func:`silhouette_points`) and the multi-view mask vote drops what the other views contradict.
    """
    from scipy.ndimage import median_filter

    notes: list[str] = []
    t_n, height, _ = smoke.shape
    limit = t_n if config.point_frames <= 0 else min(t_n, config.point_frames)
    has = np.nonzero([m.any() for m in smoke[:limit]])[0]
    if len(has) == 0:
        has = np.nonzero([m.any() for m in smoke])[0]
    depth0, how = scene_centre_depth(c2w, config, world_origin_hint)
    if len(has) == 0:
        ctr = c2w[0, :3, 3] - c2w[0, :3, 2] * depth0
        notes.append("no smoke pixel in any mask: points are a ball at the scene centre")
        return blob_points(ctr, 0.05 * depth0, config), notes
    ref = int(has[0])
    views = np.nonzero([m.any() for m in smoke])[0]
    if len(views) > config.axis_views:
        views = views[np.unique(np.round(np.linspace(0, len(views) - 1, config.axis_views)).astype(int))]
    centres = c2w[views, :3, 3]
    spread = float(np.linalg.norm(centres - centres.mean(0), axis=1).max())
    rows = np.full(height, np.nan)
    if len(views) >= 2 and spread > 1e-3 * depth0:
        rows = axis_depths(c2w, k, smoke, ref, views)
    valid = np.isfinite(rows)
    mask_rows = smoke[ref].any(axis=1)
    triangulated = bool(valid.sum() >= max(2, 0.2 * mask_rows.sum()))
    if triangulated:
        idx = np.arange(height)
        rows = np.interp(idx, idx[valid], rows[valid])
        rows = median_filter(rows, size=max(3, int(round(5 * height / 128))) | 1, mode="nearest")
        notes.append(
            f"smoke axis triangulated on {int(valid.sum())} of {int(mask_rows.sum())} rows of frame {ref} from {len(views)} views"
        )
    else:
        rows = vertical_axis_depths(c2w[ref], k[ref], height, depth0)
        notes.append(f"single-view fallback: silhouette of frame {ref} about a vertical axis at {how} ({depth0:.3g})")
    found = silhouette_points(smoke[ref], c2w[ref], k[ref], rows, config)
    if triangulated:  # one view fixes no depth: the other masks then say nothing about it
        found = consistent_points(found, c2w[views], k[views], smoke[views], config, notes)
    return found, notes
