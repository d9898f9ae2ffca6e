"""The builtin backend: structure from motion on the background of the clip (no download).

COLMAP's reconstruction of keyframes (:mod:`wildsmoke.cameras.colmap`), or a rotation-only
fallback from homographies where the camera does not move; then the smoke points from the masks
(:mod:`wildsmoke.cameras.points`) and the plane-sweep depth of the background
(:mod:`wildsmoke.cameras.stereo`).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from wildsmoke.cameras.colmap import MIN_MODEL_KEYFRAMES, background_masks, feature_frame_size, reconstruct
from wildsmoke.cameras.model import CameraConfig, Cameras
from wildsmoke.cameras.points import points_from_views, resize_masks
from wildsmoke.cameras.world import fill_points, normalise_world
from wildsmoke.core.geometry import (
    MIN_COUNT,
    MIN_DEPTH,
    MIN_FOCAL_PX,
    NORM_FLOOR,
    intrinsics,
    nearest_rotation,
    opencv_to_opengl,
    rodrigues,
    rotation_vector,
    scale_intrinsics,
)
from wildsmoke.core.imaging import resize_stack, working_size

# A reconstruction whose camera centres spread less than this x its scene depth has no baseline.
BASELINE_FLOOR = 1e-3
# Largest ratio between a homography's singular values under which K^-1 H K counts as a
# rotation (pure-rotation fallback); also guards the division by the smallest one.
SINGULAR_FLOOR = 1e-12


# ---------------------------------------------------------------------------------------------
# Backend 3: builtin structure from motion on the background + smoke points from the masks
# ---------------------------------------------------------------------------------------------
def _gray_u8(frame: np.ndarray) -> np.ndarray:
    """(H,W,3) or (H,W) float in [0,1] -> (H,W) uint8 luma."""
    f = np.asarray(frame, np.float32)
    g = f @ np.array([0.299, 0.587, 0.114], np.float32) if f.ndim == 3 else f
    return np.clip(g * 255.0 + 0.5, 0, 255).astype(np.uint8)


def _detect(frame: np.ndarray, smoke: np.ndarray, config: CameraConfig, sift) -> tuple[np.ndarray, np.ndarray]:
    """SIFT on the background of one frame: (keypoints (n,2) px, OpenCV convention (pixel
    centres at integers) of the working size, descriptors (n,128) float32)."""
    height, width = smoke.shape
    keep = background_masks(smoke[None], config)[0]
    gray = _gray_u8(frame)
    size = feature_frame_size(height, width, config)
    if size != (width, height):
        gray = cv2.resize(gray, size, interpolation=cv2.INTER_CUBIC)
        keep = cv2.resize(keep, size, interpolation=cv2.INTER_NEAREST)
    kp, des = sift.detectAndCompute(gray, keep)
    if des is None or len(kp) == 0:
        return np.zeros((0, 2)), np.zeros((0, 128), np.float32)
    sx, sy = gray.shape[1] / width, gray.shape[0] / height
    pts = np.array([k.pt for k in kp], np.float64)
    pts = np.stack([(pts[:, 0] + 0.5) / sx - 0.5, (pts[:, 1] + 0.5) / sy - 0.5], axis=1)
    return pts, des.astype(np.float32)


def _mutual_matches(d1: np.ndarray, d2: np.ndarray, ratio: float) -> np.ndarray:
    """Mutual nearest neighbours passing Lowe's ratio test both ways: (m,2) index pairs."""
    if len(d1) < 2 or len(d2) < 2:
        return np.zeros((0, 2), np.int64)
    bf = cv2.BFMatcher(cv2.NORM_L2)

    def one_way(a, b):
        best = np.full(len(a), -1, np.int64)
        for m in bf.knnMatch(a, b, k=2):
            if len(m) == 2 and m[0].distance < ratio * m[1].distance:
                best[m[0].queryIdx] = m[0].trainIdx
        return best

    f12, f21 = one_way(d1, d2), one_way(d2, d1)
    q = np.nonzero(f12 >= 0)[0]
    q = q[f21[f12[q]] == q]
    return np.stack([q, f12[q]], axis=1)


def _interpolate_poses(known: np.ndarray, c2w_known: np.ndarray, t_all: int) -> np.ndarray:
    """Poses (t_all,4,4) at every frame from poses at sorted frame indices ``known``: rotations
    by slerp, centres linearly; constant beyond the ends."""
    out = np.tile(np.eye(4), (t_all, 1, 1))
    for t in range(t_all):
        j = int(np.searchsorted(known, t))
        if j < len(known) and known[j] == t:
            out[t] = c2w_known[j]
            continue
        if j == 0 or j == len(known):
            out[t] = c2w_known[0 if j == 0 else -1]
            continue
        a, b = j - 1, j
        s = (t - known[a]) / max(known[b] - known[a], MIN_COUNT)
        ra, rb = c2w_known[a, :3, :3], c2w_known[b, :3, :3]
        rel = rotation_vector(ra.T @ rb)
        out[t, :3, :3] = ra @ rodrigues((s * rel)[None])[0]
        out[t, :3, 3] = (1 - s) * c2w_known[a, :3, 3] + s * c2w_known[b, :3, 3]
    return out


def _rotation_only(
    feats: list, kf: np.ndarray, size: tuple[int, int], config: CameraConfig, notes: list[str]
) -> tuple[np.ndarray, float]:
    """Pure-rotation fallback: OpenCV camera-to-world rotations (n_kf,3,3) chained from the
    homographies of consecutive keyframes, and the focal (px) for which ``K^-1 H K`` is
    closest to a rotation (``fallback_focal`` when the camera does not turn)."""
    width, height = size
    side = max(width, height)
    homs = []
    for i in range(len(kf) - 1):
        m = _mutual_matches(feats[i][1], feats[i + 1][1], config.ratio_test)
        hm = None
        if len(m) >= config.min_matches:
            try:
                hm, _ = cv2.findHomography(feats[i][0][m[:, 0]], feats[i + 1][0][m[:, 1]], cv2.RANSAC, config.ransac_px)
            except cv2.error:
                hm = None
        homs.append(hm)
    good = [h for h in homs if h is not None]
    if len(good) < len(homs):
        notes.append(f"rotation-only: {len(homs) - len(good)} keyframe steps without a homography (held still)")
    corners = np.array([[0, 0, 1], [width, 0, 1], [0, height, 1], [width, height, 1.0]])
    moved = 0.0
    for h in good:
        p = corners @ h.T
        moved = max(moved, float(np.abs(p[:, :2] / np.maximum(np.abs(p[:, 2:]), NORM_FLOOR) - corners[:, :2]).max()))
    f = config.fallback_focal * side
    if moved > 2.0 and good:
        grid = np.geomspace(config.focal_min, config.focal_max, 60) * side
        cost = []
        for fc in grid:
            k = intrinsics(max(fc, MIN_FOCAL_PX), max(fc, MIN_FOCAL_PX), width / 2 - 0.5, height / 2 - 0.5)
            kinv = np.linalg.inv(k)  # f >= MIN_FOCAL_PX: invertible
            c = 0.0
            for h in good:
                s = np.linalg.svd(kinv @ h @ k, compute_uv=False)
                c += math.log(max(s[0], SINGULAR_FLOOR) / max(s[2], SINGULAR_FLOOR))
            cost.append(c)
        f = float(grid[int(np.argmin(cost))])
        notes.append(f"rotation-only: focal {f:.1f} px from the homographies")
    else:
        notes.append(f"rotation-only: the camera barely turns; focal set to fallback_focal ({f:.1f} px)")
    f = max(f, MIN_FOCAL_PX)  # K is invertible for f > 0
    k = intrinsics(f, f, width / 2 - 0.5, height / 2 - 0.5)
    kinv = np.linalg.inv(k)
    w2c = [np.eye(3)]
    for h in homs:
        if h is None:
            w2c.append(w2c[-1])
            continue
        m = kinv @ h @ k
        det = np.linalg.det(m)
        m = m / np.cbrt(det) if abs(det) > SINGULAR_FLOOR else m
        w2c.append(nearest_rotation(m) @ w2c[-1])
    return np.stack([r.T for r in w2c]), f


def builtin(frames: np.ndarray, masks: np.ndarray, config: CameraConfig = CameraConfig(), threads: int = 1) -> Cameras:
    """Cameras from the background alone, then smoke points from the masks.

    frames (T,H,W,3) float RGB in [0,1]; masks (T,H',W') soft in [0,1] (resized to H,W);
    ``threads``: how many COLMAP mappings run at once.
    1. Keyframes (at most ``max_keyframes``, evenly spaced) reconstructed by COLMAP
       (:func:`wildsmoke.cameras.colmap.reconstruct`: SIFT outside the dilated smoke masks,
       exhaustive verified matching, incremental mapping with one focal refined from
       ``focal_prior``).
    2. No model (pure rotation, static camera, too few background matches), a focal outside
       [``focal_min``, ``focal_max``] x max(W,H) or no baseline: fallback with rotations from
       the homographies of consecutive keyframes, every centre at one point, the points from
       the single-view silhouette at unit depth (``strict`` raises ValueError instead).
    3. Non-keyframes (and keyframes that failed to register) are interpolated (slerp).
    4. Points: the smoke of the first frame with a mask, its axis depth triangulated per row
       from the masks of up to ``axis_views`` frames, filled as a body of revolution, checked
       against the other masks, voxel downsampled (:func:`points_from_views`); then the
       normalised world (module docstring).
    5. Depth: plane-sweep stereo of the background (:func:`background_depth`, at ``stereo_size``
       px), NaN under the smoke and where not confident; none after the fallback.
    """
    frames = np.asarray(frames)
    if frames.ndim != 4 or frames.shape[-1] != 3:
        raise ValueError(f"frames must be (T,H,W,3), got {frames.shape}")
    t_n, height, width = frames.shape[:3]
    masks = np.asarray(masks)
    if masks.ndim != 3 or len(masks) != t_n:
        raise ValueError(f"masks has shape {masks.shape}: expected (T,H,W) with T = {t_n} frames")
    if t_n < 2:
        raise ValueError("builtin needs at least two frames")
    notes: list[str] = []
    smoke = resize_masks(masks, height, width) > config.mask_threshold
    n_kf = min(t_n, max(3, config.max_keyframes))
    kf = np.unique(np.round(np.linspace(0, t_n - 1, n_kf)).astype(int))
    n_kf = len(kf)
    side = max(width, height)
    rec = reconstruct(frames[kf], smoke[kf], config, threads)
    if rec is None:
        notes.append(f"COLMAP registered fewer than {MIN_MODEL_KEYFRAMES} of {n_kf} keyframes")
    else:
        centres = rec.c2w[rec.registered, :3, 3]
        spread = float(np.linalg.norm(centres - centres.mean(0), axis=1).max())
        notes.append(
            f"COLMAP: focal {rec.focal:.1f} px ({rec.focal / side:.3f} x max(W,H)), {int(rec.registered.sum())}/{n_kf} "
            f"keyframes, {rec.points} points, mean error {rec.error_px:.2f} px; the focal of each of "
            f"{len(rec.run_focals)} runs: " + ", ".join(f"{f / side:.3f}" for f in rec.run_focals)
        )
        finite = np.all(np.isfinite(rec.c2w)) and math.isfinite(rec.focal)
        f_ok = config.focal_min * side <= rec.focal <= config.focal_max * side
        if not finite or spread < BASELINE_FLOOR * max(rec.scene_depth, MIN_DEPTH) or not f_ok:
            notes.append("reconstruction degenerate (no baseline or focal out of range)")
            rec = None
    degenerate = rec is None
    if degenerate:
        if config.strict:
            raise ValueError(
                "builtin: degenerate camera motion (pure rotation, static camera or too few "
                "background matches); no baseline to triangulate the smoke"
            )
        notes.append("no baseline (pure rotation, static camera or too few matches): rotation-only fallback")
        sift = cv2.SIFT_create(nfeatures=config.sift_features, contrastThreshold=config.sift_contrast)
        feats = [_detect(frames[t], smoke[t], config, sift) for t in kf]
        r_c2w, f = _rotation_only(feats, kf, (width, height), config, notes)
        c2w_cv = np.tile(np.eye(4), (n_kf, 1, 1))
        c2w_cv[:, :3, :3] = r_c2w
        known = kf
    else:
        f = rec.focal
        c2w_cv = rec.c2w[rec.registered]
        known = kf[rec.registered]
        if len(known) < n_kf:
            notes.append(f"{n_kf - len(known)} keyframes not registered: interpolated")
    c2w_cv = _interpolate_poses(known, c2w_cv, t_n)
    if len(known) < t_n:
        notes.append(f"{t_n - len(known)} frames interpolated between keyframes")
    c2w = opencv_to_opengl(c2w_cv)
    k = np.tile(intrinsics(f, f, width / 2.0, height / 2.0), (t_n, 1, 1))
    pcfg = config
    if degenerate:
        pcfg = _replace(config, single_view_depth=config.single_view_depth or 1.0)
    found, n2 = points_from_views(c2w, k, smoke, pcfg, world_origin_hint=False)
    notes += n2
    points = fill_points(found, config, notes, "builtin")
    c2w, points, sim, n3 = normalise_world(c2w, points, config.level_world)
    depth = None
    if config.stereo_size > 0 and not degenerate:
        depth = background_depth(frames, masks, c2w, k, config.stereo_size)
        n3.append(f"plane-sweep depth of the background at {100.0 * float(np.isfinite(depth).mean()):.1f}% of the pixels")
    elif config.stereo_size > 0:
        n3.append("no baseline: no plane-sweep depth")
    return Cameras(c2w, k, points, width, height, "builtin", notes + n3, sim, depth=depth)


def background_depth(frames: np.ndarray, masks: np.ndarray, c2w: np.ndarray, k: np.ndarray, side: int) -> np.ndarray:
    """(T,H,W) float32 plane-sweep depth (:func:`wildsmoke.cameras.stereo.plane_sweep_depth`, NaN
    where not confident) of frames (T,H,W,3) in [0,1] with soft masks (T,H',W'), OpenGL c2w
    (T,4,4) and K (T,3,3) px, swept at ``side`` px on the long side (never upscaled) and
    upsampled to (H,W) by nearest neighbour, so no NaN blends into a depth."""
    # imported here: the sweep runs in torch, whose import (1.3-1.7 s) a scene with DUSt3R's cameras does not need
    from wildsmoke.cameras.stereo import plane_sweep_depth

    t_n, height, width = frames.shape[:3]
    size = working_size(height, width, side)
    small_k = scale_intrinsics(np.asarray(k, np.float64), (height, width), size)
    small_masks = resize_stack(resize_masks(masks, height, width), size)
    depth, _ = plane_sweep_depth(resize_stack(frames, size), c2w, small_k, small_masks)
    return resize_stack(depth, (height, width), nearest=True).astype(np.float32)


def _replace(config: CameraConfig, **kw) -> CameraConfig:
    from dataclasses import replace

    return replace(config, **kw)
