"""The DUSt3R backend: a global alignment's poses, focals and pointmaps, in the normalised world.

The geometry stage reads ``dust3r.npz`` once (:mod:`wildsmoke.io.dust3r`) and makes its
:class:`~wildsmoke.cameras.pointmaps.Geometry`; here that geometry and the smoke masks become
:class:`Cameras` with per-frame depth and smoke surface points. Pure numpy.
"""

from __future__ import annotations

import numpy as np

from wildsmoke.cameras.model import CameraConfig, Cameras
from wildsmoke.cameras.pointmaps import DUST3R_MIN_CONF, Geometry, GeometryConfig, dust3r_depth, dust3r_geometry
from wildsmoke.cameras.points import blob_points, consistent_points, resize_masks
from wildsmoke.cameras.world import fill_points, normalise_world, remove_outliers
from wildsmoke.core.geometry import MIN_DEPTH, POINT_FLIP, closest_point_to_rays

# A pointmap pixel inside a smoke mask joins its frame's surface points only if its distance
# from the camera is within this fraction of the frame's median: masked pixels where the smoke
# is thin show the background behind it (DESIGN.md: the pointmap is the smoke's surface only
# where it is opaque enough), several times farther away.
FRAME_POINT_DEPTH_BAND = 0.25


# ---------------------------------------------------------------------------------------------
# Backend 1: DUSt3R
# ---------------------------------------------------------------------------------------------
def from_dust3r(
    poses: np.ndarray,
    focals: np.ndarray,
    pp: np.ndarray,
    pts3d: np.ndarray,
    conf: np.ndarray,
    masks: np.ndarray,
    working_size: tuple[int, int],
    conf_threshold: float = GeometryConfig.conf_threshold,
    config: CameraConfig = CameraConfig(),
) -> Cameras:
    """Import a DUSt3R global alignment (the arrays of ``dust3r.npz``, format in DESIGN.md) in one call.

    :func:`wildsmoke.cameras.pointmaps.dust3r_geometry` at ``conf_threshold`` (arrays, shapes and
    units there), then :func:`cameras_from_geometry` with ``masks`` (T,H',W') soft smoke masks in
    [0,1], T = N. The stages make the two steps apart (the geometry stage, then the cameras stage).
    """
    geometry = dust3r_geometry(poses, focals, pp, pts3d, conf, working_size, GeometryConfig(conf_threshold))
    return cameras_from_geometry(geometry, masks, config)


def cameras_from_geometry(geometry: Geometry, masks: np.ndarray, config: CameraConfig = CameraConfig()) -> Cameras:
    """The DUSt3R backend: :class:`Cameras` in the normalised world from a :class:`Geometry` and the smoke masks.

    masks (T,H',W') soft smoke masks in [0,1] (T = the geometry's frames).
    Points: pointmap pixels of the first ``point_frames`` frames (all when 0) where the mask
    (resized to h,w) > mask_threshold AND conf > the geometry's ``conf_threshold`` (point and
    conf finite: a NaN pixel, as :func:`wildsmoke.io.dust3r.read_dust3r` leaves a dropped one, is
    never kept, not even by the fallbacks; its depth is NaN), flipped by diag(1,-1,-1), far
    outliers dropped, voxel-downsampled to min_points..max_points.
    Fallbacks (each adds a note): fewer than min_points pixels -> the threshold is lowered,
    halving (threshold - 1) up to ``conf_steps`` times, then every masked pixel is kept; still
    too few -> jittered copies are added; no smoke pixel at all -> a ball at the scene centre.
    Frame points: see :func:`dust3r_frame_points` (the threshold as finally used); depth: see
    :func:`wildsmoke.cameras.pointmaps.dust3r_depth` (the same threshold, in the normalised world).
    """
    thr = float(geometry.conf_threshold)
    pts3d, conf, c2w, k = geometry.pts3d, geometry.conf, geometry.c2w, geometry.K
    masks = np.asarray(masks)
    n = len(c2w)
    hp, wp = pts3d.shape[1:3]
    width, height = geometry.width, geometry.height
    if masks.ndim != 3 or len(masks) != n:
        raise ValueError(f"masks has shape {masks.shape}: expected (T,H,W) with T = {n} (the dust3r.npz frames)")
    notes: list[str] = list(geometry.notes)
    sx, sy = width / wp, height / hp

    frames = np.arange(n if config.point_frames <= 0 else min(n, config.point_frames))
    smoke = resize_masks(masks[frames], hp, wp) > config.mask_threshold
    pts = pts3d[frames].astype(np.float64) * POINT_FLIP
    cf = conf[frames].astype(np.float64)
    # a pixel counts only where its point and its confidence are both finite (read_dust3r drops the
    # others; the fallback below keeps every masked pixel whatever its confidence, so say it here too)
    base = smoke & np.all(np.isfinite(pts), axis=-1) & np.isfinite(cf)
    sel = base & (cf > thr)
    steps = 0
    while sel.sum() < config.min_points and steps < config.conf_steps and thr > DUST3R_MIN_CONF:
        thr = DUST3R_MIN_CONF + 0.5 * (thr - DUST3R_MIN_CONF)
        sel = base & (cf > thr)
        steps += 1
    if sel.sum() < config.min_points:
        sel = base
        if base.any():
            notes.append(f"conf: only {int(base.sum())} masked pixels pass; kept every masked pixel")
    elif steps:
        notes.append(f"conf: threshold lowered to {thr:.3f} to keep {config.min_points} points")
    found = pts[sel]
    if len(found) > 100_000:
        found = found[np.random.default_rng(config.seed).choice(len(found), 100_000, replace=False)]
    kp = k.copy()
    kp[:, :2] /= np.array([[sx], [sy]])  # intrinsics in px of the pointmap
    all_smoke = resize_masks(masks, hp, wp) > config.mask_threshold
    found = consistent_points(found, c2w, kp, all_smoke, config, notes)
    found, dropped = remove_outliers(found, config.outlier_factor)
    if dropped:
        notes.append(f"dropped {dropped} far outlier points")
    if len(found) == 0:
        point, _ = closest_point_to_rays(c2w[:, :3, 3], -c2w[:, :3, 2])
        if point is None:
            mid = pts3d[0, hp // 2, wp // 2].astype(np.float64) * POINT_FLIP
            point = mid if np.all(np.isfinite(mid)) else c2w[0, :3, 3] - c2w[0, :3, 2]
        depth = float(np.linalg.norm(point - c2w[0, :3, 3]))
        if smoke.any() and not base.any():
            notes.append("no finite pointmap pixel inside the smoke masks: points are a ball at the scene centre")
        else:
            notes.append("no smoke pixel in any mask: points are a ball at the scene centre")
        found = blob_points(point, 0.05 * max(depth, MIN_DEPTH), config)
    points = fill_points(found, config, notes, "dust3r")
    surface = dust3r_frame_points(pts3d, conf, all_smoke, c2w, thr, config)
    c2w, points, sim, n2 = normalise_world(c2w, points, config.level_world)
    frame_points = [p @ sim[:3, :3].T + sim[:3, 3] for p in surface]
    depth = dust3r_depth(pts3d, conf, c2w, sim, thr, (width, height))
    return Cameras(c2w, k, points, width, height, "dust3r", notes + n2, sim, frame_points, depth)


def dust3r_frame_points(
    pts3d: np.ndarray, conf: np.ndarray, smoke: np.ndarray, c2w: np.ndarray, conf_threshold: float, config: CameraConfig
) -> list[np.ndarray]:
    """Each frame's smoke surface points from its own pointmap, in the flipped DUSt3R world.

    pts3d (T,h,w,3) DUSt3R (OpenCV) world; conf (T,h,w) raw; smoke (T,h,w) bool masks at the
    pointmap size; c2w (T,4,4) OpenGL cameras in the flipped world. Per frame: finite pixels
    inside the mask with conf above ``conf_threshold``, flipped by diag(1,-1,-1); those whose
    camera distance is within FRAME_POINT_DEPTH_BAND of the frame's median are kept, at most
    ``config.frame_points`` of them (a seeded random subset). Returns T arrays (P_t,3), P_t >= 0.
    """
    if config.frame_points == 0:
        return [np.zeros((0, 3)) for _ in range(len(pts3d))]
    rng = np.random.default_rng(config.seed)
    out = []
    for t in range(len(pts3d)):
        sel = smoke[t] & (conf[t] > conf_threshold) & np.all(np.isfinite(pts3d[t]), axis=-1)
        pts = pts3d[t][sel].astype(np.float64) * POINT_FLIP
        if len(pts) == 0:
            out.append(np.zeros((0, 3)))
            continue
        distance = np.linalg.norm(pts - c2w[t, :3, 3], axis=1)
        median = float(np.median(distance))
        pts = pts[np.abs(distance - median) <= FRAME_POINT_DEPTH_BAND * median]
        if len(pts) > config.frame_points:
            pts = pts[rng.choice(len(pts), config.frame_points, replace=False)]
        out.append(pts)
    return out
