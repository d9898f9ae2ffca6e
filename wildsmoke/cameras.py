"""Cameras and initial smoke points for every frame of a clip (paper Sec. 3.2, App. A.2-A.3).

Pure numpy / scipy / OpenCV, no file I/O: the caller loads ``dust3r.npz`` or ``info.json``.

Output (:class:`Cameras`): per frame ``c2w (T,4,4)`` camera-to-world in the OpenGL convention
(x right, y up, the camera looks along -z), ``K (T,3,3)`` in pixels of the working size
``(W,H)`` with pixel ``(col j, row i)`` covering ``[j, j+1) x [i, i+1)`` (so its centre is at
``j + 0.5``, and ``cx = W/2`` is the image centre; DUSt3R's pointmaps and the ground truth use
the same convention), and initial smoke points ``points (N,3)``, ``min_points <= N <= max_points``
(100-300 by default); the DUSt3R backend also gives ``frame_points``, each frame's own smoke
surface points from its pointmap (the views stage takes its depths from them). Project a world
point ``X`` with ``x_c = R^T (X - C)``, ``u = fx x_c/(-z_c) + cx``, ``v = cy - fy y_c/(-z_c)``.

World unit (every backend): the world is translated so that the smoke points' centroid is the
origin, rotated so that +y is up, and scaled so that the mean distance from the camera centres
to the origin is 1.0. "Up" is the direction perpendicular to all the cameras' x axes (exact
for cameras without roll that pan or orbit, like a person filming or a drone); when the x
axes span less than ~10 deg (static or almost static camera) or ``level_world`` is off, the
input world's up is kept (DUSt3R / builtin: the up of camera 0 after the ``F`` flip;
transforms: the calibrated world's +y). Camera 0 is then turned about y to look towards -z.
The similarity applied is returned as ``Cameras.source_to_world``.

Backends: :func:`from_dust3r` (import a DUSt3R global alignment), :func:`from_transforms`
(calibrated NeRF-style cameras), :func:`builtin` (structure from motion on the background,
then the smoke from its masks). :func:`evaluate_cameras` and :func:`plot_cameras`
report and draw the result.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.ndimage import map_coordinates

# ---------------------------------------------------------------------------------------------
# Numerical guards (each used at the line it protects).
# ---------------------------------------------------------------------------------------------
# Floor for the length of a vector before it is normalised (directions, axes, quaternion-free
# rotation vectors). Vectors shorter than this are treated as zero.
NORM_FLOOR = 1e-12
# Points closer to the camera plane than this (in the units of the camera's world) are treated
# as behind the camera: no perspective division by a smaller depth.
MIN_DEPTH = 1e-6
# Mean camera-to-centre distance below which the world is not rescaled (all cameras at the
# smoke centroid: the unit is undefined, the scale is left at 1 and a note says so).
MIN_SCALE_DISTANCE = 1e-9
# Smallest voxel edge tried when downsampling, relative to the point cloud's extent.
MIN_VOXEL_FRACTION = 1e-6
# Rotation angle (rad) under which Rodrigues' formula uses its Taylor expansion.
SMALL_ANGLE = 1e-8
# Smallest field of view (rad) accepted for ``camera_angle_x``: tan(fov/2) stays away from 0 and
# from infinity (fov < pi - MIN_FOV).
MIN_FOV = 1e-3
# Smallest eigenvalue (per ray, of sum(I - d d^T)) for the closest point to a bundle of rays
# to be well defined: rays spread over less than ~1 deg are treated as parallel.
RAY_MIN_EIGENVALUE = 3e-4
# Second-smallest eigenvalue (per camera) of the scatter of camera x axes needed to level the
# world from them: about +-10 deg of spread in heading.
LEVEL_MIN_EIGENVALUE = 0.01
# Floor for the weights of a weighted mean (empty masks, zero densities).
WEIGHT_FLOOR = 1e-12
# Floor for the GT path length and the GT focal when errors are made relative to them.
RELATIVE_FLOOR = 1e-12
# Floor for variances in the similarity (Umeyama) alignment.
VARIANCE_FLOOR = 1e-18
# Smallest raw DUSt3R confidence (DUSt3R's confidence is 1 + exp(x) >= 1).
DUST3R_MIN_CONF = 1.0
# Smallest focal length (px) accepted anywhere.
MIN_FOCAL_PX = 1e-3
# Largest ratio between a homography's singular values under which K^-1 H K counts as a
# rotation (pure-rotation fallback); also guards the division by the smallest one.
SINGULAR_FLOOR = 1e-12

# Rays whose direction per unit depth has a component along a vertical plane's normal below
# this (more than ~89 deg from facing it) do not meet the plane at a usable depth.
FACING_FLOOR = 1e-2

# Floor for the number of items a sum is divided by (empty selections give 0, not NaN).
MIN_COUNT = 1
# Levenberg-Marquardt: damping added to the diagonal on top of lambda x diag, so that blocks
# of unseen parameters (a point behind every camera, the scale gauge) stay invertible.
LM_DAMPING_FLOOR = 1e-9

# A pointmap pixel inside a smoke mask joins its frame's surface points only if its distance
# from the camera is within this fraction of the frame's median: masked pixels where the smoke
# is thin show the background behind it (DESIGN.md: the pointmap is the smoke's surface only
# where it is opaque enough), several times farther away.
FRAME_POINT_DEPTH_BAND = 0.25

# DUSt3R (OpenCV) -> OpenGL, world y up: C_gl = F C_cv F, x' = diag(1,-1,-1) x.
F_FLIP = np.diag([1.0, -1.0, -1.0, 1.0])
POINT_FLIP = np.diag(F_FLIP)[:3]  # the same flip for points: x' = x * POINT_FLIP


@dataclass(frozen=True)
class CameraConfig:
    """Settings of the camera stage. Units and ranges in the comment of each field."""

    # -- points (all backends)
    min_points: int = 100  # fewest initial smoke points, [1, max_points]
    max_points: int = 300  # most initial smoke points, [min_points, 10^5]
    target_points: int = 200  # what the voxel-size bisection aims for, [min_points, max_points]
    mask_threshold: float = 0.5  # a mask value above this is smoke, (0, 1)
    point_frames: int = 1  # points describe the first n frames (the smoke at t = 0 by default:
    #                        frame 0 holds the reference mask); 0 = all frames, [0, T]
    min_occupancy: float = 0.5  # downsampling drops voxels with fewer points than this x the
    #                              median voxel count, [0, 1]
    outlier_factor: float = 3.0  # drop points farther than this x the 90th-percentile distance
    #                              from the median point (background seen through a mask), [1, inf)
    consistency_vote: float = 0.9  # keep a point that projects inside the (dilated) smoke masks
    #                                in at least this fraction of the frames that see it (relaxed
    #                                to 0.5 while fewer than min_points remain); 0 = off, [0, 1]
    consistency_dilate: float = 0.0  # mask dilation for that check, fraction of max(W,H), [0, 0.5]
    level_world: bool = True  # level "up" from the cameras' x axes (see module docstring)
    seed: int = 0  # random generator seed (subsampling, jitter), any int

    # -- from_dust3r
    conf_threshold: float = 2.0  # keep pixels with raw DUSt3R confidence above this, [1, inf)
    conf_steps: int = 6  # fallback: halve (threshold - 1) this many times, [0, 20]
    frame_points: int = 400  # most surface points kept per frame (random subset), [0, 10^5]; 0 = none

    # -- from_transforms / single-view fallback
    single_view_depth: float = 0.0  # depth of the smoke (source world units) when one view
    #                                 cannot triangulate it; 0 = automatic (see docs), [0, inf)

    # -- builtin: features and matching
    max_keyframes: int = 64  # frames used for structure from motion (evenly spaced), [3, T]
    feature_size: int = 256  # long side (px) frames are upscaled to for SIFT, [64, 4096]
    sift_features: int = 1500  # SIFT features per keyframe, [50, 20000]
    sift_contrast: float = 0.02  # SIFT contrast threshold, (0, 0.1]
    mask_dilate: float = 0.03  # smoke mask dilation before detection, fraction of max(W,H), [0, 0.5]
    border: float = 0.02  # keypoints nearer the image border are dropped, fraction of max(W,H)
    ratio_test: float = 0.8  # Lowe's ratio, (0, 1)
    match_window: int = 8  # match each keyframe with the next n keyframes, [1, 64]
    ransac_px: float = 1.0  # fundamental-matrix RANSAC threshold, px of the working size, > 0
    min_matches: int = 15  # fewest verified matches for a keyframe pair to count, [8, inf)
    min_parallax_px: float = 0.75  # 75th-percentile homography residual showing a baseline, px, > 0
    # -- builtin: focal search and bundle adjustment
    focal_min: float = 0.5  # smallest focal tried, x max(W,H), > 0
    focal_max: float = 3.0  # largest focal tried, x max(W,H), > focal_min
    focal_steps: int = 6  # focals tried (log-spaced, plus the prior) by the search, [1, 50]
    focal_prior: float = 1.2  # prior focal, x max(W,H) (COLMAP's default guess), > 0
    focal_prior_sigma: float = 0.25  # prior width (log units), [0, inf); 0 = focal fixed at the
    #                                  search result
    focal_tolerance: float = 1.0  # keep the prior unless another focal's median error times
    #                               (1 + this) is below the prior's, [0, inf)
    search_keyframes: int = 32  # keyframes used by the focal search, [3, max_keyframes]
    fallback_focal: float = 1.2  # focal when it cannot be observed (static camera), x max(W,H)
    pnp_px: float = 3.0  # PnP RANSAC threshold, px, > 0
    min_pnp_points: int = 12  # fewest 2D-3D matches to register a keyframe, [6, inf)
    huber_px: float = 1.0  # Huber scale of the bundle adjustment, px, > 0
    ba_iterations: int = 60  # Levenberg-Marquardt iterations of the final adjustment, [1, 1000]
    search_iterations: int = 12  # ... of the adjustments inside each reconstruction, [1, 1000]
    max_tracks: int = 4000  # tracks kept for bundle adjustment (longest first), [50, inf)
    # -- builtin / transforms: smoke points from the masks
    axis_views: int = 32  # most views used to triangulate the smoke's axis (evenly spaced), [2, T]
    silhouette_shrink: float = 0.5  # fill only this inner fraction of each silhouette chord, (0, 1]
    strict: bool = False  # builtin: raise ValueError on degenerate motion instead of the fallback


@dataclass
class Cameras:
    """Per-frame cameras and the initial smoke points, in the normalised world (module docs).

    c2w (T,4,4) OpenGL camera-to-world; K (T,3,3) px of the working size; points (N,3);
    width, height: the working size (px); backend: "dust3r" | "transforms" | "builtin";
    notes: warnings and fallbacks taken, in words; source_to_world (4,4): the similarity
    ``x_world = s R x_source + t`` applied to the backend's own world (after the F flip for
    DUSt3R); frame_points: per frame (P_t,3) smoke surface points measured in that frame
    (DUSt3R pointmaps), or None when the backend measures no per-frame depth; depth: (T,H,W)
    float32 each working pixel's depth along its camera's view axis (world units) from the
    pointmaps (smoke surface or background, whichever DUSt3R saw), NaN where not confident, or
    None likewise.
    """

    c2w: np.ndarray
    K: np.ndarray
    points: np.ndarray
    width: int
    height: int
    backend: str
    notes: list[str] = field(default_factory=list)
    source_to_world: np.ndarray = field(default_factory=lambda: np.eye(4))
    frame_points: list[np.ndarray] | None = None
    depth: np.ndarray | None = None


# ---------------------------------------------------------------------------------------------
# Small geometry helpers
# ---------------------------------------------------------------------------------------------
def _unit(v: np.ndarray) -> np.ndarray:
    """Normalise along the last axis; vectors shorter than NORM_FLOOR stay (near) zero."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, NORM_FLOOR)


def rotation_angle_deg(r: np.ndarray) -> np.ndarray:
    """Angle (deg) of rotation matrices (...,3,3)."""
    cos = (np.trace(r, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def _rodrigues(rvec: np.ndarray) -> np.ndarray:
    """Rotation vectors (n,3) -> matrices (n,3,3), vectorised."""
    theta = np.linalg.norm(rvec, axis=1)
    small = theta < SMALL_ANGLE
    safe = np.where(small, 1.0, theta)  # theta < SMALL_ANGLE: Taylor limits below
    k = rvec  # [r]x with a = sin(t)/t, b = (1 - cos(t))/t^2 (Taylor limits 1 and 1/2)
    kx = np.zeros((len(rvec), 3, 3))
    kx[:, 0, 1], kx[:, 0, 2], kx[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    kx[:, 1, 0], kx[:, 2, 0], kx[:, 2, 1] = k[:, 2], -k[:, 1], k[:, 0]
    a = np.where(small, 1.0, np.sin(theta) / safe)[:, None, None]
    b = np.where(small, 0.5, (1.0 - np.cos(theta)) / safe**2)[:, None, None]
    kk = np.einsum("nij,njk->nik", kx, kx)
    return np.eye(3)[None] + a * kx + b * kk


def _rotvec(r: np.ndarray) -> np.ndarray:
    """Rotation matrix (3,3) -> rotation vector (3,) (cv2.Rodrigues)."""
    return cv2.Rodrigues(np.asarray(r, np.float64))[0].ravel()


def _project_rotation(m: np.ndarray) -> np.ndarray:
    """Closest rotation (3,3) to a matrix, by SVD."""
    u, _, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(u @ vt)) or 1.0
    return u @ np.diag([1.0, 1.0, d]) @ vt


def _rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest rotation (3,3) taking unit vector a to unit vector b."""
    a, b = _unit(a), _unit(b)
    v = np.cross(a, b)
    s = np.linalg.norm(v)
    c = float(np.dot(a, b))
    if s < SMALL_ANGLE:
        if c > 0:
            return np.eye(3)
        # opposite: turn by pi about any axis perpendicular to a
        axis = _unit(np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0]))
        return 2.0 * np.outer(axis, axis) - np.eye(3)
    return _rodrigues((v / max(s, NORM_FLOOR) * math.atan2(s, c))[None])[0]


def intrinsics(fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    """3x3 pinhole matrix."""
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def project_gl(points: np.ndarray, c2w: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Project world points (N,3) with one OpenGL camera: (uv (N,2) px, depth (N,) along -z).

    Points with depth <= MIN_DEPTH get uv = NaN-free sentinels (-1e9) and must be masked by
    ``depth > MIN_DEPTH``.
    """
    rot, centre = c2w[:3, :3], c2w[:3, 3]
    xc = (points - centre) @ rot
    depth = -xc[:, 2]
    front = depth > MIN_DEPTH
    safe = np.where(front, depth, 1.0)
    u = np.where(front, k[0, 0] * xc[:, 0] / safe + k[0, 2], -1e9)
    v = np.where(front, k[1, 2] - k[1, 1] * xc[:, 1] / safe, -1e9)
    return np.stack([u, v], axis=1), depth


def pixel_indices(points: np.ndarray, c2w: np.ndarray, k: np.ndarray, height: int, width: int
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The pixels world points (N,3) fall in, seen by one OpenGL camera with an image (height, width):
    flat indices ``row * width + col`` (N,) int64 (0 where not seen), depths (N,), and whether each
    point is in front of the camera and inside the image (N,) bool (pixel (col j, row i) covers
    [j, j+1) x [i, i+1))."""
    uv, depth = project_gl(points, c2w, k)
    col, row = np.floor(uv[:, 0]), np.floor(uv[:, 1])
    inside = (depth > MIN_DEPTH) & (col >= 0) & (col < width) & (row >= 0) & (row < height)
    index = np.where(inside, row, 0.0).astype(np.int64) * width + np.where(inside, col, 0.0).astype(np.int64)
    return index, depth, inside


def pixel_bins(points: np.ndarray, c2w: np.ndarray, k: np.ndarray, height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`pixel_indices` of the n points seen only: flat indices (n,) and depths (n,)."""
    index, depth, inside = pixel_indices(points, c2w, k, height, width)
    return index[inside], depth[inside]


def pixel_centres(height: int, width: int) -> np.ndarray:
    """Pixel coordinates uv (H*W, 2) of every pixel centre of an image, row by row."""
    j, i = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    return np.stack([j.ravel(), i.ravel()], axis=1)


def view_rays(k: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Camera-space directions (N,3) of the rays through pixels uv (N,2), per unit depth (z_c = -1)."""
    return np.stack([(uv[:, 0] - k[0, 2]) / max(k[0, 0], MIN_FOCAL_PX), (k[1, 2] - uv[:, 1]) / max(k[1, 1], MIN_FOCAL_PX),
                     -np.ones(len(uv))], axis=1)


def lift_gl(uv: np.ndarray, depth: np.ndarray, c2w: np.ndarray, k: np.ndarray) -> np.ndarray:
    """World points (N,3) of pixels uv (N,2) at ``depth (N,)`` along one OpenGL camera's view axis: the inverse of :func:`project_gl`."""
    return (view_rays(k, uv) * depth[:, None]) @ c2w[:3, :3].T + c2w[:3, 3]


def camera_rays_gl(c2w: np.ndarray, k: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """World directions (N,3), unit, of the rays through pixels uv (N,2) of one OpenGL camera."""
    return _unit(view_rays(k, uv) @ c2w[:3, :3].T)


def closest_point_to_rays(origins: np.ndarray, dirs: np.ndarray, weights: np.ndarray | None = None):
    """Least-squares point nearest to rays (N,3)+(N,3): (point (3,) or None when the rays are
    (nearly) parallel, smallest eigenvalue per ray)."""
    w = np.ones(len(origins)) if weights is None else np.asarray(weights, float)
    dirs = _unit(dirs)
    proj = np.eye(3)[None] - dirs[:, :, None] * dirs[:, None, :]
    a = (w[:, None, None] * proj).sum(0)
    b = (w[:, None, None] * proj @ origins[:, :, None]).sum(0)[:, 0]
    eig = float(np.linalg.eigvalsh(a)[0]) / max(float(w.sum()), WEIGHT_FLOOR)
    if eig < RAY_MIN_EIGENVALUE:
        return None, eig
    return np.linalg.solve(a, b), eig


def opencv_to_opengl(c2w_cv: np.ndarray) -> np.ndarray:
    """DUSt3R / OpenCV camera-to-world (...,4,4) (x right, y down, looks along +z) -> OpenGL
    camera-to-world in the y-flipped world: ``C_gl = F C_cv F``, F = diag(1,-1,-1,1) (the left F
    is the paper's world flip ``C' = F C``, the right one flips the camera axes)."""
    return F_FLIP @ np.asarray(c2w_cv, np.float64) @ F_FLIP


# ---------------------------------------------------------------------------------------------
# Normalisation and downsampling (shared by every backend)
# ---------------------------------------------------------------------------------------------
def apply_similarity(c2w: np.ndarray, points: np.ndarray, sim: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Apply ``x' = s R x + t`` (sim (4,4) = [[sR, t], [0, 1]]) to cameras (T,4,4) and points (N,3)."""
    scale = np.cbrt(np.linalg.det(sim[:3, :3]))
    rot = sim[:3, :3] / max(scale, NORM_FLOOR)
    out = c2w.copy()
    out[:, :3, :3] = rot[None] @ c2w[:, :3, :3]
    out[:, :3, 3] = c2w[:, :3, 3] @ sim[:3, :3].T + sim[:3, 3]
    return out, points @ sim[:3, :3].T + sim[:3, 3]


def world_up(c2w: np.ndarray, level: bool = True) -> tuple[np.ndarray, str]:
    """Estimate "up" (3,) from cameras (T,4,4): the unit vector perpendicular to all camera x axes
    (cameras without roll), its sign towards the cameras' mean up; or, when the x axes span
    too little or ``level`` is off, the input world's +y."""
    mean_up = _unit(c2w[:, :3, 1].mean(0))
    if not level:
        return np.array([0.0, 1.0, 0.0]), "kept the input world's +y as up"
    xs = c2w[:, :3, 0]
    scatter = xs.T @ xs / max(len(xs), MIN_COUNT)
    evals, evecs = np.linalg.eigh(scatter)
    if evals[1] < LEVEL_MIN_EIGENVALUE:
        return np.array([0.0, 1.0, 0.0]), "camera x axes span too little heading to level the world: kept the input +y as up"
    up = evecs[:, 0]
    if np.dot(up, mean_up) < 0:
        up = -up
    return up, "levelled: up is perpendicular to the cameras' x axes"


def normalise_world(
    c2w: np.ndarray, points: np.ndarray, level: bool = True, centre: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """Normalise the world (module docstring): points' centroid (or ``centre``) at the origin,
    +y up, camera 0 looking towards -z, mean camera distance 1.

    c2w (T,4,4) OpenGL, points (N,3). Returns (c2w, points, sim (4,4), notes).
    """
    notes: list[str] = []
    up, how = world_up(c2w, level)
    notes.append(how)
    rot = _rotation_between(up, np.array([0.0, 1.0, 0.0]))
    fwd = rot @ (-c2w[0, :3, 2])
    horiz = np.array([fwd[0], 0.0, fwd[2]])
    if np.linalg.norm(horiz) > 1e-3:
        yaw = _rotation_between(_unit(horiz), np.array([0.0, 0.0, -1.0]))
        rot = yaw @ rot
    origin = centre if centre is not None else (points.mean(0) if len(points) else c2w[:, :3, 3].mean(0))
    centres = (c2w[:, :3, 3] - origin) @ rot.T
    dist = float(np.linalg.norm(centres, axis=1).mean())
    if dist < MIN_SCALE_DISTANCE:
        notes.append("cameras sit at the smoke centroid: world scale left at 1")
        scale = 1.0
    else:
        scale = 1.0 / max(dist, MIN_SCALE_DISTANCE)
    sim = np.eye(4)
    sim[:3, :3] = scale * rot
    sim[:3, 3] = -scale * rot @ origin
    c2w_n, pts_n = apply_similarity(c2w, points, sim)
    return c2w_n, pts_n, sim, notes


def _voxel_counts(points: np.ndarray, voxel: float, min_occupancy: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Occupied voxels of edge ``voxel``: (inverse index (N,), counts (M,), kept (M,) bool),
    kept = count >= min_occupancy x the median count."""
    keys = np.floor((points - points.min(0)) / max(voxel, NORM_FLOOR)).astype(np.int64)
    _, inv, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    kept = counts >= min_occupancy * float(np.median(counts))
    return inv.ravel(), counts, kept


def _voxel_means(points: np.ndarray, voxel: float, min_occupancy: float) -> np.ndarray:
    """Mean of the points in each kept voxel of edge ``voxel``: (M,3)."""
    inv, counts, kept = _voxel_counts(points, voxel, min_occupancy)
    sums = np.zeros((len(counts), 3))
    np.add.at(sums, inv, points)
    return (sums / np.maximum(counts, MIN_COUNT)[:, None])[kept]


def voxel_downsample(
    points: np.ndarray, min_points: int = 100, max_points: int = 300, target: int = 200, seed: int = 0,
    max_input: int = 100_000, min_occupancy: float = 0.0,
) -> tuple[np.ndarray, float, list[str]]:
    """Voxel-grid downsampling to ``min_points..max_points`` points (N,3) -> (M,3).

    The voxel edge is found by bisection (log scale) so that the number of kept voxels is
    close to ``target``; each voxel gives the mean of its points. Voxels holding fewer than
    ``min_occupancy`` x the median count are dropped (sparse strays: background seen through
    a mask's rim is a thin band, the smoke a filled patch). Fewer than ``min_points``
    input points are returned as they are (the caller decides the fallback); when no voxel size
    lands in range (many coincident points) a random subset is taken. Inputs larger than
    ``max_input`` are randomly subsampled first (speed). Returns (points, voxel edge or 0, notes).
    """
    points = np.asarray(points, np.float64)
    notes: list[str] = []
    if len(points) <= max_points:
        return points.copy(), 0.0, notes
    rng = np.random.default_rng(seed)
    if len(points) > max_input:
        points = points[rng.choice(len(points), max_input, replace=False)]
    extent = float(np.max(points.max(0) - points.min(0)))
    if extent <= 0.0:
        notes.append("all points coincide: random subset")
        return points[rng.choice(len(points), min(len(points), target), replace=False)], 0.0, notes
    lo, hi = math.log(extent * MIN_VOXEL_FRACTION), math.log(extent * 2.0)
    best = None
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        v = math.exp(mid)
        n = int(_voxel_counts(points, v, min_occupancy)[2].sum())
        if min_points <= n <= max_points and (best is None or abs(n - target) < abs(best[1] - target)):
            best = (v, n)
        if n > target:
            lo = mid
        elif n < target:
            hi = mid
        else:
            break
        if hi - lo < 1e-4:
            break
    if best is None:
        notes.append("no voxel size gives a count in range: random subset")
        return points[rng.choice(len(points), target, replace=False)], 0.0, notes
    return _voxel_means(points, best[0], min_occupancy), best[0], notes


def _fill_points(points: np.ndarray, config: CameraConfig, notes: list[str], what: str) -> np.ndarray:
    """Bring a point set (N,3), N >= 1, into [min_points, max_points]: downsample, or, when too
    few, add jittered copies (std = half the median spacing, or 1% of the extent)."""
    pts, _, n2 = voxel_downsample(points, config.min_points, config.max_points, config.target_points, config.seed,
                                  min_occupancy=config.min_occupancy)
    notes.extend(n2)
    if len(pts) < config.min_points:
        rng = np.random.default_rng(config.seed)
        extent = float(np.max(pts.max(0) - pts.min(0))) if len(pts) > 1 else 0.0
        spacing = extent / max(len(pts), MIN_COUNT) ** (1.0 / 3.0)
        scale = 0.5 * spacing if spacing > 0 else 0.01
        need = config.min_points - len(pts)
        extra = pts[rng.integers(0, len(pts), need)] + rng.normal(0.0, scale, (need, 3))
        notes.append(f"{what}: only {len(pts)} points; padded to {config.min_points} with jittered copies")
        pts = np.concatenate([pts, extra])
    return pts


def _remove_outliers(points: np.ndarray, factor: float) -> tuple[np.ndarray, int]:
    """Drop points (N,3) farther from the median point than ``factor`` x the 90th-percentile distance."""
    if len(points) < 10:
        return points, 0
    med = np.median(points, axis=0)
    d = np.linalg.norm(points - med, axis=1)
    keep = d <= factor * max(float(np.percentile(d, 90)), NORM_FLOOR)
    return points[keep], int((~keep).sum())


# ---------------------------------------------------------------------------------------------
# Masks and single-view points
# ---------------------------------------------------------------------------------------------
def _resize_masks(masks: np.ndarray, height: int, width: int) -> np.ndarray:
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


def silhouette_points(mask: np.ndarray, c2w: np.ndarray, k: np.ndarray, row_depth: np.ndarray,
                      config: CameraConfig) -> np.ndarray:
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
            dirs = np.stack([camera_rays_gl(c2w[v], k[v], uv[i: i + 1])[0] for i, v in enumerate(vs)])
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


def _consistent(points: np.ndarray, c2w: np.ndarray, k: np.ndarray, smoke: np.ndarray, config: CameraConfig,
                notes: list[str]) -> np.ndarray:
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


def _blob(centre: np.ndarray, radius: float, config: CameraConfig) -> np.ndarray:
    """``target_points`` points (N,3) uniformly in a ball (last-resort fallback)."""
    rng = np.random.default_rng(config.seed)
    d = _unit(rng.normal(size=(config.target_points, 3)))
    r = radius * np.cbrt(rng.uniform(size=(config.target_points, 1)))
    return centre + d * r


def _check_config(config: CameraConfig) -> None:
    if not 1 <= config.min_points <= config.target_points <= config.max_points:
        raise ValueError(
            f"need 1 <= min_points <= target_points <= max_points, got "
            f"{config.min_points}, {config.target_points}, {config.max_points}"
        )
    if not 0 <= config.frame_points <= 100_000:
        raise ValueError(f"frame_points = {config.frame_points}: expected 0..100000")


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
    conf_threshold: float | None = None,
    config: CameraConfig = CameraConfig(),
) -> Cameras:
    """Import a DUSt3R global alignment (the arrays of ``dust3r.npz``, format in DESIGN.md).

    poses (N,4,4) OpenCV cam-to-world in DUSt3R's world; focals (N,) or (N,1) and pp (N,2) in
    px of the pointmap size (h,w); pts3d (N,h,w,3); conf (N,h,w) raw (>= 1); masks (T,H',W')
    soft smoke masks in [0,1] (T = N); working_size (W,H) px. ``conf_threshold`` overrides
    ``config.conf_threshold``.

    Cameras: ``C_gl = F C_cv F`` with F = diag(1,-1,-1,1); intrinsics scaled by (W/w, H/h).
    Points: pointmap pixels of the first ``point_frames`` frames (all when 0) where the mask
    (resized to h,w) > mask_threshold AND conf > threshold (point and conf finite: a NaN pixel,
    as :func:`wildsmoke.io.dust3r.read_dust3r` leaves a dropped one, is never kept, not even by
    the fallbacks; its depth is NaN), flipped by diag(1,-1,-1), far
    outliers dropped, voxel-downsampled to min_points..max_points.
    Fallbacks (each adds a note): fewer than min_points pixels -> the threshold is lowered,
    halving (threshold - 1) up to ``conf_steps`` times, then every masked pixel is kept; still
    too few -> jittered copies are added; no smoke pixel at all -> a ball at the scene centre.
    Frame points: see :func:`dust3r_frame_points` (the threshold as finally used); depth: see
    :func:`dust3r_depth` (the same threshold).
    """
    _check_config(config)
    thr = float(config.conf_threshold if conf_threshold is None else conf_threshold)
    poses = np.asarray(poses, np.float64)
    focals = np.asarray(focals, np.float64).reshape(-1)
    pp = np.asarray(pp, np.float64)
    pts3d = np.asarray(pts3d)
    conf = np.asarray(conf)
    masks = np.asarray(masks)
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
    if masks.ndim != 3 or len(masks) != n:
        raise ValueError(f"masks has shape {masks.shape}: expected (T,H,W) with T = {n} (the dust3r.npz frames)")
    if not (np.all(np.isfinite(poses)) and np.all(np.isfinite(focals)) and np.all(np.isfinite(pp))):
        raise ValueError("dust3r.npz: poses, focals or pp contain NaN or inf")
    if np.any(focals <= MIN_FOCAL_PX):
        raise ValueError(f"dust3r.npz: focals must be positive, min {focals.min()}")
    width, height = int(working_size[0]), int(working_size[1])
    if min(width, height) < 1:
        raise ValueError(f"working_size must be (W,H) >= 1 px, got {working_size}")
    notes: list[str] = []
    sx, sy = width / wp, height / hp
    if abs(sx / sy - 1.0) > 0.01:
        notes.append(f"working aspect differs from the pointmap's ({sx:.3f} vs {sy:.3f}): non-square rescale")
    k = np.zeros((n, 3, 3))
    k[:, 0, 0], k[:, 1, 1] = focals * sx, focals * sy
    k[:, 0, 2], k[:, 1, 2] = pp[:, 0] * sx, pp[:, 1] * sy
    k[:, 2, 2] = 1.0
    c2w = opencv_to_opengl(poses)

    frames = np.arange(n if config.point_frames <= 0 else min(n, config.point_frames))
    smoke = _resize_masks(masks[frames], hp, wp) > config.mask_threshold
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
    all_smoke = _resize_masks(masks, hp, wp) > config.mask_threshold
    found = _consistent(found, c2w, kp, all_smoke, config, notes)
    found, dropped = _remove_outliers(found, config.outlier_factor)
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
        found = _blob(point, 0.05 * max(depth, MIN_DEPTH), config)
    points = _fill_points(found, config, notes, "dust3r")
    surface = dust3r_frame_points(pts3d, conf, all_smoke, c2w, thr, config)
    c2w, points, sim, n2 = normalise_world(c2w, points, config.level_world)
    frame_points = [p @ sim[:3, :3].T + sim[:3, 3] for p in surface]
    depth = dust3r_depth(pts3d, conf, c2w, sim, thr, (width, height))
    return Cameras(c2w, k, points, width, height, "dust3r", notes + n2, sim, frame_points, depth)


def dust3r_depth(pts3d: np.ndarray, conf: np.ndarray, c2w: np.ndarray, source_to_world: np.ndarray,
                 conf_threshold: float, working_size: tuple[int, int]) -> np.ndarray:
    """Each pixel's depth (T,H,W) float32 along its camera's view axis, world units, from the pointmaps.

    pts3d (T,h,w,3) DUSt3R (OpenCV) world; conf (T,h,w) raw; c2w (T,4,4) OpenGL cameras in the
    normalised world, ``source_to_world`` the similarity from the flipped DUSt3R world to it;
    working_size (W,H). Pixels with conf <= ``conf_threshold``, non-finite points or points on or
    behind the camera are NaN. A pointmap of another size is resampled to the nearest pixel
    (interpolating would blend the smoke's depth with the background's across its edge).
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


def dust3r_frame_points(pts3d: np.ndarray, conf: np.ndarray, smoke: np.ndarray, c2w: np.ndarray,
                        conf_threshold: float, config: CameraConfig) -> list[np.ndarray]:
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


# ---------------------------------------------------------------------------------------------
# Backend 2: calibrated NeRF-style cameras
# ---------------------------------------------------------------------------------------------
def _points_from_views(c2w: np.ndarray, k: np.ndarray, smoke: np.ndarray, config: CameraConfig,
                       world_origin_hint: bool) -> tuple[np.ndarray, list[str]]:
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
        return _blob(ctr, 0.05 * depth0, config), notes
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
        notes.append(f"smoke axis triangulated on {int(valid.sum())} of {int(mask_rows.sum())} rows of frame {ref} "
                     f"from {len(views)} views")
    else:
        rows = vertical_axis_depths(c2w[ref], k[ref], height, depth0)
        notes.append(f"single-view fallback: silhouette of frame {ref} about a vertical axis at {how} ({depth0:.3g})")
    found = silhouette_points(smoke[ref], c2w[ref], k[ref], rows, config)
    if triangulated:  # one view fixes no depth: the other masks then say nothing about it
        found = _consistent(found, c2w[views], k[views], smoke[views], config, notes)
    return found, notes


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
    working size, principal point at the image centre. Points: :func:`_points_from_views`
    (the smoke's axis triangulated from the masks when the cameras move), else the
    single-view fallback at the scene centre's depth (where the principal axes meet, else the
    calibrated world origin's depth, or ``single_view_depth``). The calibrated world's +y is
    kept as up.
    """
    _check_config(config)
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
    c2w[:, :3, :3] = np.stack([_project_rotation(r) for r in tm[:, :3, :3]])  # drop any scale
    smoke = _resize_masks(masks, height, width) > config.mask_threshold
    found, notes = _points_from_views(c2w, k, smoke, config, world_origin_hint=True)
    points = _fill_points(found, config, notes, "transforms")
    c2w, points, sim, n2 = normalise_world(c2w, points, level=False)
    return Cameras(c2w, k, points, width, height, "transforms", notes + n2, sim)


# ---------------------------------------------------------------------------------------------
# Evaluation and pictures
# ---------------------------------------------------------------------------------------------
def umeyama(src: np.ndarray, dst: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """Similarity (s, R (3,3), t (3,)) minimising sum |s R src + t - dst|^2; src, dst (N,3).

    Degenerate sources (all points equal) give s = 1, R = I."""
    mu_s, mu_d = src.mean(0), dst.mean(0)
    xs, xd = src - mu_s, dst - mu_d
    var_s = float((xs**2).sum() / max(len(src), MIN_COUNT))
    if var_s < VARIANCE_FLOOR:
        return 1.0, np.eye(3), mu_d - mu_s
    cov = xd.T @ xs / max(len(src), MIN_COUNT)
    u, d, vt = np.linalg.svd(cov)
    sgn = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        sgn[2, 2] = -1.0
    rot = u @ sgn @ vt
    scale = float(np.trace(np.diag(d) @ sgn) / var_s)
    return scale, rot, mu_d - scale * rot @ mu_s


def sample_density(density: np.ndarray, grid_lo: np.ndarray, voxel: float, points: np.ndarray) -> np.ndarray:
    """Trilinear samples (N,) of a grid (X,Y,Z) whose cell (i,j,k) is centred at
    ``grid_lo + (idx + 0.5) * voxel``; zero outside."""
    idx = (np.asarray(points, np.float64) - np.asarray(grid_lo, np.float64)) / max(float(voxel), NORM_FLOOR) - 0.5
    return map_coordinates(np.asarray(density, np.float32), idx.T, order=1, mode="constant", cval=0.0)


def evaluate_cameras(
    c2w: np.ndarray,
    K: np.ndarray,
    points: np.ndarray,
    gt_c2w: np.ndarray,
    gt_K: np.ndarray,
    gt_density: np.ndarray,
    grid_lo: np.ndarray,
    voxel: float,
    density_frame: int = 0,
    min_gap: int = 4,
    density_fraction: float = 0.01,
) -> dict:
    """Figures of merit against ground truth (pure numpy). Shapes: c2w, gt_c2w (T,4,4) OpenGL;
    K (T,3,3) or (3,3), gt_K likewise, both in px of the same image size; points (N,3);
    gt_density (X,Y,Z) or (T,X,Y,Z) (``density_frame`` picks one), cells centred at
    ``grid_lo + (i+0.5) voxel``.

    One similarity maps the estimate to the GT world: Umeyama on the camera centres. Then:
    centre errors relative to the GT path length, rotation errors (deg) after alignment,
    relative focal errors, relative-rotation errors (deg, alignment-free) over all frame pairs
    at least ``min_gap`` apart, and the fraction of points where the GT density (trilinear)
    exceeds ``density_fraction`` of that frame's maximum.

    The points are also scored after a second similarity, fitted to the whole poses: the
    centres and the points one unit along each principal axis (the unit is the estimate's,
    scaled into GT by the centres' alignment). On a short arc of noisy centres the first
    alignment leaves the rotation about the arc's chord loose (dev_light's builtin cameras then
    point 4 deg away from the truth after it, 2 deg after this one), which moves smoke a
    camera-to-smoke distance away by that angle: an error of the alignment, not of where the
    points sit relative to the cameras. ``points_inside_frac_pose_aligned`` holds that score.
    """
    c2w, gt_c2w = np.asarray(c2w, np.float64), np.asarray(gt_c2w, np.float64)
    t_n = len(c2w)
    k = np.broadcast_to(np.asarray(K, np.float64), (t_n, 3, 3))
    gk = np.broadcast_to(np.asarray(gt_K, np.float64), (t_n, 3, 3))
    c_est, c_gt = c2w[:, :3, 3], gt_c2w[:, :3, 3]
    scale, rot, trans = umeyama(c_est, c_gt)
    pose_sim = umeyama(np.concatenate([c_est, c_est - c2w[:, :3, 2]]),
                       np.concatenate([c_gt, c_gt - gt_c2w[:, :3, 2] * scale]))
    path = float(np.linalg.norm(np.diff(c_gt, axis=0), axis=1).sum())
    aligned = c_est @ (scale * rot).T + trans
    cerr = np.linalg.norm(aligned - c_gt, axis=1) / max(path, RELATIVE_FLOOR)
    rerr = rotation_angle_deg(np.swapaxes(gt_c2w[:, :3, :3], 1, 2) @ (rot[None] @ c2w[:, :3, :3]))
    ferr = np.abs(k[:, 0, 0] / np.maximum(gk[:, 0, 0], RELATIVE_FLOOR) - 1.0)
    ii, jj = np.nonzero(np.arange(t_n)[None, :] - np.arange(t_n)[:, None] >= min_gap)
    rel_e = np.swapaxes(c2w[ii, :3, :3], 1, 2) @ c2w[jj, :3, :3]
    rel_g = np.swapaxes(gt_c2w[ii, :3, :3], 1, 2) @ gt_c2w[jj, :3, :3]
    rel = rotation_angle_deg(np.swapaxes(rel_g, 1, 2) @ rel_e) if len(ii) else np.zeros(1)
    dens = np.asarray(gt_density, np.float32)
    if dens.ndim == 4:
        dens = dens[density_frame]
    level = density_fraction * float(dens.max())

    def inside_frac(sim: tuple[float, np.ndarray, np.ndarray]) -> float:
        s, r, tr = sim
        vals = sample_density(dens, grid_lo, voxel, np.asarray(points, np.float64) @ (s * r).T + tr)
        return float((vals > level).mean()) if len(vals) else 0.0

    return {
        "frames": int(t_n),
        "align_scale": float(scale),
        "gt_path_length": path,
        "centre_err_max_rel": float(cerr.max()),
        "centre_err_mean_rel": float(cerr.mean()),
        "rot_err_max_deg": float(rerr.max()),
        "rot_err_median_deg": float(np.median(rerr)),
        "focal_err_rel": float(ferr.mean()),
        "focal_err_max_rel": float(ferr.max()),
        "focal_mean_px": float(k[:, 0, 0].mean()),
        "rel_rot_err_median_deg": float(np.median(rel)),
        "rel_rot_err_max_deg": float(np.max(rel)),
        "rel_rot_pairs": int(len(ii)),
        "points": int(len(points)),
        "points_inside_frac": inside_frac((scale, rot, trans)),
        "points_inside_frac_pose_aligned": inside_frac(pose_sim),
        "density_frame": int(density_frame),
    }


def plot_cameras(c2w: np.ndarray, points: np.ndarray, size: int = 256) -> np.ndarray:
    """Picture (size, 2*size, 3) float32 RGB in [0,1]: top view (x right, z down the image) and
    side view (z right, y up) of the camera path (blue, camera 0 red, viewing directions as
    ticks) and the points (grey), orthographic, drawn with cv2."""
    c2w = np.asarray(c2w, np.float64)
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    centres = c2w[:, :3, 3]
    allp = np.concatenate([centres, pts]) if len(pts) else centres
    lo, hi = allp.min(0), allp.max(0)
    span = max(float(np.max(hi - lo)), NORM_FLOOR)
    tick = 0.12 * span
    mid = 0.5 * (lo + hi)
    img = np.ones((size, 2 * size, 3), np.float32)
    for panel, (a, b, flip) in enumerate(((0, 2, False), (2, 1, True))):
        ox = panel * size

        def px(p, a=a, b=b, flip=flip, ox=ox):
            x = (p[..., a] - mid[a]) / (1.2 * span) * size + size / 2 + ox
            y = (p[..., b] - mid[b]) / (1.2 * span) * size
            y = size / 2 - y if flip else size / 2 + y
            return np.stack([x, y], -1).round().astype(np.int32)

        for q in px(pts):
            cv2.circle(img, (int(q[0]), int(q[1])), 1, (0.55, 0.55, 0.55), -1)
        path = px(centres)
        cv2.polylines(img, [path.reshape(-1, 1, 2)], False, (0.1, 0.3, 0.9), 1, cv2.LINE_AA)
        ends = px(centres - c2w[:, :3, 2] * tick)
        step = max(1, len(centres) // 12)
        for i in range(0, len(centres), step):
            cv2.line(img, tuple(map(int, path[i])), tuple(map(int, ends[i])), (0.1, 0.3, 0.9), 1, cv2.LINE_AA)
        cv2.line(img, tuple(map(int, path[0])), tuple(map(int, ends[0])), (0.9, 0.1, 0.1), 2, cv2.LINE_AA)
        cv2.circle(img, tuple(map(int, path[0])), 3, (0.9, 0.1, 0.1), -1)
        origin = px(np.zeros(3))
        cv2.drawMarker(img, (int(origin[0]), int(origin[1])), (0.0, 0.6, 0.0), cv2.MARKER_CROSS, 8, 1)
        cv2.putText(img, "top (x, z)" if panel == 0 else "side (z, y)", (ox + 6, 16),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0.0, 0.0, 0.0), 1, cv2.LINE_AA)
    cv2.line(img, (size, 0), (size, size - 1), (0.0, 0.0, 0.0), 1)
    return np.clip(img, 0.0, 1.0)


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
    side = max(height, width)
    bg = np.ones((height, width), np.uint8)
    dil = int(round(config.mask_dilate * side))
    if smoke.any():
        grown = cv2.dilate(smoke.astype(np.uint8), np.ones((2 * dil + 1, 2 * dil + 1), np.uint8)) if dil > 0 else smoke
        bg[grown > 0] = 0
    b = int(round(config.border * side))
    if b > 0:
        bg[:b], bg[-b:], bg[:, :b], bg[:, -b:] = 0, 0, 0, 0
    gray = _gray_u8(frame)
    scale = max(1.0, config.feature_size / side)
    if scale > 1.0:
        size = (int(round(width * scale)), int(round(height * scale)))
        gray = cv2.resize(gray, size, interpolation=cv2.INTER_CUBIC)
        bg = cv2.resize(bg, size, interpolation=cv2.INTER_NEAREST)
    kp, des = sift.detectAndCompute(gray, bg * 255)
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


def _verify_pair(p1: np.ndarray, p2: np.ndarray, config: CameraConfig) -> tuple[np.ndarray | None, float]:
    """Fundamental-matrix RANSAC on matched points (m,2)+(m,2): (inlier mask or None, parallax
    px = 75th percentile of the residuals of the best homography over those inliers)."""
    if len(p1) < max(8, config.min_matches):
        return None, 0.0
    try:
        _, inl = cv2.findFundamentalMat(p1, p2, cv2.USAC_MAGSAC, config.ransac_px, 0.999, 5000)
    except cv2.error:
        return None, 0.0
    if inl is None or int(inl.sum()) < config.min_matches:
        return None, 0.0
    inl = inl.ravel().astype(bool)
    a, b = p1[inl], p2[inl]
    try:
        hmat, _ = cv2.findHomography(a, b, cv2.RANSAC, config.ransac_px)
    except cv2.error:
        hmat = None
    if hmat is None:
        return inl, float("inf")
    proj = np.c_[a, np.ones(len(a))] @ hmat.T
    w = np.where(np.abs(proj[:, 2]) > NORM_FLOOR, proj[:, 2], NORM_FLOOR)
    res = np.linalg.norm(proj[:, :2] / w[:, None] - b, axis=1)
    return inl, float(np.percentile(res, 75))


def _tracks(feats: list, pairs: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Tracks from verified pairwise matches (connected components; a track seen twice in one
    frame is dropped). Returns observations (cam (M,), track (M,), uv (M,2)) and the number of
    tracks."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    sizes = np.array([len(f[0]) for f in feats])
    offs = np.concatenate([[0], np.cumsum(sizes)])
    total = int(offs[-1])
    rows, cols = [], []
    for (a, b), (m, *_) in pairs.items():
        rows.append(offs[a] + m[:, 0])
        cols.append(offs[b] + m[:, 1])
    if not rows or total == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 2)), 0
    r, c = np.concatenate(rows), np.concatenate(cols)
    graph = coo_matrix((np.ones(len(r)), (r, c)), shape=(total, total))
    _, label = connected_components(graph, directed=False)
    cam = np.repeat(np.arange(len(feats)), sizes)
    size = np.bincount(label)
    key = label * len(feats) + cam
    dup = np.bincount(key, minlength=int(key.max()) + 1)[key] > 1
    bad = np.zeros(len(size), bool)
    bad[label[dup]] = True
    keep = (size[label] >= 2) & ~bad[label]
    uv = np.concatenate([f[0] for f in feats])
    _, track = np.unique(label[keep], return_inverse=True)
    return cam[keep], track.ravel(), uv[keep], int(track.max()) + 1 if keep.any() else 0


class _Recon:
    """Incremental reconstruction state: OpenCV world-to-camera R (n,3,3), t (n,3); points X."""

    def __init__(self, n_cams: int, n_tracks: int, f: float, cx: float, cy: float):
        self.f, self.cx, self.cy = f, cx, cy
        self.R = np.tile(np.eye(3), (n_cams, 1, 1))
        self.t = np.zeros((n_cams, 3))
        self.reg = np.zeros(n_cams, bool)
        self.X = np.zeros((n_tracks, 3))
        self.hasX = np.zeros(n_tracks, bool)
        self.fixed = 0

    @property
    def k(self) -> np.ndarray:
        return intrinsics(self.f, self.f, self.cx, self.cy)

    def residuals(self, cam: np.ndarray, trk: np.ndarray, uv: np.ndarray) -> np.ndarray:
        """Reprojection error (M,) px of observations; inf behind the camera."""
        xc = np.einsum("mij,mj->mi", self.R[cam], self.X[trk]) + self.t[cam]
        z = xc[:, 2]
        front = z > MIN_DEPTH
        safe = np.where(front, z, 1.0)
        p = np.stack([self.f * xc[:, 0] / safe + self.cx, self.f * xc[:, 1] / safe + self.cy], 1)
        return np.where(front, np.linalg.norm(p - uv, axis=1), np.inf)


def _triangulate(rec: _Recon, cam: np.ndarray, trk: np.ndarray, uv: np.ndarray, config: CameraConfig) -> None:
    """Triangulate (DLT, two views: the first and last registered observation) every track that
    has two registered views and no point yet; keep points in front of both views, with
    reprojection error < 2 pnp_px and a ray angle above 1 deg."""
    ok = rec.reg[cam] & ~rec.hasX[trk]
    if not ok.any():
        return
    c, tr, p = cam[ok], trk[ok], uv[ok]
    order = np.lexsort((c, tr))
    c, tr, p = c[order], tr[order], p[order]
    first = np.r_[True, tr[1:] != tr[:-1]]
    last = np.r_[tr[1:] != tr[:-1], True]
    i0, i1 = np.nonzero(first)[0], np.nonzero(last)[0]
    multi = i1 > i0
    i0, i1 = i0[multi], i1[multi]
    if len(i0) == 0:
        return
    k = rec.k
    pa = np.einsum("ij,njk->nik", k, np.concatenate([rec.R[c[i0]], rec.t[c[i0], :, None]], 2))
    pb = np.einsum("ij,njk->nik", k, np.concatenate([rec.R[c[i1]], rec.t[c[i1], :, None]], 2))
    ua, ub = p[i0], p[i1]
    a = np.stack([ua[:, 0, None] * pa[:, 2] - pa[:, 0], ua[:, 1, None] * pa[:, 2] - pa[:, 1],
                  ub[:, 0, None] * pb[:, 2] - pb[:, 0], ub[:, 1, None] * pb[:, 2] - pb[:, 1]], 1)
    _, _, vt = np.linalg.svd(a)
    h = vt[:, -1]
    w = np.where(np.abs(h[:, 3]) > NORM_FLOOR, h[:, 3], NORM_FLOOR)
    x = h[:, :3] / w[:, None]
    # checks: depth, reprojection, ray angle
    good = np.abs(h[:, 3]) > NORM_FLOOR
    for pm, uu in ((pa, ua), (pb, ub)):
        xh = np.einsum("nij,nj->ni", pm, np.c_[x, np.ones(len(x))])
        z = xh[:, 2]
        good &= z > MIN_DEPTH
        zs = np.where(z > MIN_DEPTH, z, 1.0)
        good &= np.linalg.norm(xh[:, :2] / zs[:, None] - uu, axis=1) < 2.0 * config.pnp_px
    ca = -np.einsum("nji,nj->ni", rec.R[c[i0]], rec.t[c[i0]])
    cb = -np.einsum("nji,nj->ni", rec.R[c[i1]], rec.t[c[i1]])
    ra, rb = _unit(x - ca), _unit(x - cb)
    good &= np.einsum("ni,ni->n", ra, rb) < math.cos(math.radians(1.0))
    rec.X[tr[i0[good]]] = x[good]
    rec.hasX[tr[i0[good]]] = True


def _skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrices (n,3,3) of vectors (n,3)."""
    s = np.zeros((len(v), 3, 3))
    s[:, 0, 1], s[:, 0, 2], s[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    s[:, 1, 0], s[:, 2, 0], s[:, 2, 1] = v[:, 2], -v[:, 1], v[:, 0]
    return s


def _bundle_adjust(rec: _Recon, cam, trk, uv, config: CameraConfig, iterations: int, free_focal: bool,
                   prior: tuple[float, float] | None = None) -> float:
    """Sparse bundle adjustment: Levenberg-Marquardt with the Schur complement on the points,
    analytic Jacobians, Huber loss (scale ``huber_px``) by reweighting. Optimises the
    registered cameras but the fixed one (rotation as a left increment, translation), the
    triangulated points and, when ``free_focal``, the shared focal, optionally under a prior
    ``(f0 px, weight px^2)`` adding ``weight/2 (ln f/f0)^2``. Updates ``rec``; returns the final
    robust cost per observation (inf when there is nothing to adjust)."""
    use = rec.reg[cam] & rec.hasX[trk]
    if use.sum() < 10:
        return float("inf")
    c, tr, p = cam[use], trk[use], uv[use]
    cams = np.nonzero(rec.reg)[0]
    cams = cams[cams != rec.fixed]
    nc = len(cams)
    cam_col = np.full(len(rec.reg), -1)
    cam_col[cams] = np.arange(nc)
    pts, pi = np.unique(tr, return_inverse=True)
    pi = pi.ravel()
    npt = len(pts)
    ci = cam_col[c]
    moving = ci >= 0
    nf = 1 if free_focal else 0
    ncp = 6 * nc + nf
    m = len(c)
    delta = config.huber_px

    def evaluate(rr, tt, xx, f):
        rx = np.einsum("mij,mj->mi", rr[c], xx[tr])
        xc = rx + tt[c]
        z = xc[:, 2]
        front = z > MIN_DEPTH
        zs = np.where(front, z, 1.0)
        q = xc[:, :2] / zs[:, None]
        res = f * q + np.array([rec.cx, rec.cy]) - p
        n = np.linalg.norm(res, axis=1)
        cost = np.where(n <= delta, 0.5 * n**2, delta * (n - 0.5 * delta))
        cost = np.where(front, cost, 0.5 * delta * delta * 100.0)
        total = float(cost.sum())
        if free_focal and prior is not None:
            total += 0.5 * prior[1] * math.log(max(f, MIN_FOCAL_PX) / max(prior[0], MIN_FOCAL_PX)) ** 2
        return total, res, n, front, rx, xc, zs, q

    rr, tt, xx, f = rec.R.copy(), rec.t.copy(), rec.X.copy(), rec.f
    cost, res, n, front, rx, xc, zs, q = evaluate(rr, tt, xx, f)
    lam = 1e-3
    for _ in range(max(1, iterations)):
        w = np.where(n <= delta, 1.0, delta / np.maximum(n, NORM_FLOOR)) * front
        a = np.zeros((m, 2, 3))
        inv_z = 1.0 / zs
        a[:, 0, 0] = f * inv_z
        a[:, 1, 1] = f * inv_z
        a[:, 0, 2] = -f * q[:, 0] * inv_z
        a[:, 1, 2] = -f * q[:, 1] * inv_z
        j_rot = -np.matmul(a, _skew(rx))
        j_c = np.concatenate([j_rot, a], axis=2) * moving[:, None, None]  # (m,2,6)
        j_x = np.matmul(a, rr[c])  # (m,2,3)
        j_f = q  # (m,2)
        wr = w[:, None] * res
        jcw = j_c * w[:, None, None]
        u_blk = _scatter_sum(ci[moving], np.matmul(jcw[moving].transpose(0, 2, 1), j_c[moving]).reshape(-1, 36), nc)
        g_c = _scatter_sum(ci[moving], np.einsum("mki,mk->mi", j_c[moving], wr[moving]), nc)
        v_blk = _scatter_sum(pi, np.matmul((j_x * w[:, None, None]).transpose(0, 2, 1), j_x).reshape(-1, 9), npt)
        v_blk = v_blk.reshape(-1, 3, 3)
        g_p = _scatter_sum(pi, np.einsum("mki,mk->mi", j_x, wr), npt)
        w_obs = np.matmul(jcw.transpose(0, 2, 1), j_x)  # (m,6,3), zero for the fixed camera
        u = np.zeros((ncp, ncp))
        for k6 in range(nc):
            u[6 * k6: 6 * k6 + 6, 6 * k6: 6 * k6 + 6] = u_blk[k6].reshape(6, 6)
        g = np.zeros(ncp)
        g[: 6 * nc] = g_c.ravel()
        # dense camera x point coupling (ncp, npt, 3): a track has one observation per camera
        wd = np.zeros((ncp, npt, 3))
        wd[(6 * ci[moving])[:, None] + np.arange(6)[None], pi[moving][:, None], :] = w_obs[moving]
        if free_focal:
            jfc = np.einsum("mk,mkj->mj", j_f * w[:, None], j_c)
            u[-1, : 6 * nc] = u[: 6 * nc, -1] = _scatter_sum(ci[moving], jfc[moving], nc).ravel()
            u[-1, -1] = float((w[:, None] * j_f * j_f).sum())
            g[-1] = float((j_f * wr).sum())
            if prior is not None:
                fs = max(f, MIN_FOCAL_PX)
                u[-1, -1] += prior[1] / fs**2
                g[-1] += prior[1] * math.log(fs / max(prior[0], MIN_FOCAL_PX)) / fs
            wd[-1] = _scatter_sum(pi, np.einsum("mk,mkj->mj", j_f * w[:, None], j_x), npt)
        wflat = wd.reshape(ncp, -1)
        improved = False
        for _try in range(8):
            ud = u + lam * np.diag(np.diag(u) + LM_DAMPING_FLOOR)
            vd = v_blk + lam * (v_blk * np.eye(3)[None] + LM_DAMPING_FLOOR * np.eye(3)[None])
            try:
                vinv = np.linalg.inv(vd)
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            wv = np.matmul(wd.transpose(1, 0, 2), vinv).transpose(1, 0, 2).reshape(ncp, -1)
            schur = ud - wv @ wflat.T
            rhs = -g + wv @ g_p.ravel()
            try:
                dc = np.linalg.solve(schur, rhs) if ncp else np.zeros(0)
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            back = (wflat.T @ dc).reshape(npt, 3)
            dp = -np.einsum("nij,nj->ni", vinv, g_p + back)
            r2, t2, x2, f2 = rr.copy(), tt.copy(), xx.copy(), f
            if nc:
                d6 = dc[: 6 * nc].reshape(-1, 6)
                r2[cams] = _rodrigues(d6[:, :3]) @ rr[cams]
                t2[cams] = tt[cams] + d6[:, 3:]
            x2[pts] = xx[pts] + dp
            if free_focal:
                f2 = max(f + float(dc[-1]), MIN_FOCAL_PX)
            new = evaluate(r2, t2, x2, f2)
            if np.isfinite(new[0]) and new[0] < cost:
                rel = (cost - new[0]) / max(cost, NORM_FLOOR)
                rr, tt, xx, f = r2, t2, x2, f2
                cost, res, n, front, rx, xc, zs, q = new
                lam = max(lam / 3.0, 1e-9)
                improved = True
                break
            lam *= 5.0
        if not improved or rel < 1e-7:
            break
    rec.R, rec.t, rec.f = rr, tt, float(f)
    rec.X[pts] = xx[pts]
    return cost / max(m, MIN_COUNT)


def _scatter_sum(index: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """Row sums by group: out[g] = sum of values[index == g]; values (m,k) -> (n,k)."""
    from scipy.sparse import csr_matrix

    if len(index) == 0:
        return np.zeros((n, values.shape[1]))
    agg = csr_matrix((np.ones(len(index)), (index, np.arange(len(index)))), shape=(n, len(index)))
    return np.asarray(agg @ values)


def _register(rec: _Recon, ci: int, cam, trk, uv, config: CameraConfig) -> bool:
    """Register keyframe ``ci`` by PnP RANSAC (SQPnP) + LM refinement on the triangulated tracks."""
    sel = (cam == ci) & rec.hasX[trk]
    if sel.sum() < config.min_pnp_points:
        return False
    obj, img = rec.X[trk[sel]], uv[sel]
    try:
        ok, rvec, tvec, inl = cv2.solvePnPRansac(obj, img, rec.k, None, iterationsCount=300,
                                                 reprojectionError=config.pnp_px, confidence=0.999,
                                                 flags=cv2.SOLVEPNP_SQPNP)
    except cv2.error:
        return False
    if not ok or inl is None or len(inl) < config.min_pnp_points:
        return False
    inl = inl.ravel()
    rvec, tvec = cv2.solvePnPRefineLM(obj[inl], img[inl], rec.k, None, rvec, tvec)
    if not (np.all(np.isfinite(rvec)) and np.all(np.isfinite(tvec))):
        return False
    rec.R[ci] = cv2.Rodrigues(rvec)[0]
    rec.t[ci] = tvec.ravel()
    rec.reg[ci] = True
    return True


def _reconstruct(f: float, n_kf: int, n_tracks: int, cam, trk, uv, pairs: dict, inits: list,
                 size: tuple[int, int], config: CameraConfig, nfev: int) -> _Recon | None:
    """Incremental SfM at focal f (px): essential matrix on the first pair of ``inits`` whose
    essential-matrix inliers keep 90% of its verified matches (else the best ratio), then PnP
    registration of the keyframe with most 2D-3D matches, triangulation, periodic bundle
    adjustment at fixed focal. None when no initial pair gives a pose."""
    width, height = size
    rec = _Recon(n_kf, n_tracks, f, width / 2.0 - 0.5, height / 2.0 - 0.5)
    best = None
    for a, b in inits:
        pa, pb = pairs[(a, b)][2], pairs[(a, b)][3]
        try:
            e, emask = cv2.findEssentialMat(pa, pb, rec.k, cv2.RANSAC, 0.9999, config.ransac_px, 5000)
        except cv2.error:
            continue
        if e is None or e.shape != (3, 3):
            continue
        n_ok, r, t, _ = cv2.recoverPose(e, pa, pb, rec.k, mask=emask)
        ratio = n_ok / max(len(pa), MIN_COUNT)
        if n_ok >= config.min_matches and (best is None or ratio > best[0]):
            best = (ratio, a, b, r, t)
        if ratio >= 0.9:
            break
    if best is None:
        return None
    _, a, b, r, t = best
    rec.fixed = a
    rec.reg[a] = rec.reg[b] = True
    rec.R[b], rec.t[b] = r, t.ravel()
    _triangulate(rec, cam, trk, uv, config)
    last_ba = 2
    failed: set[int] = set()
    while True:
        cand = [i for i in range(n_kf) if not rec.reg[i] and i not in failed]
        if not cand:
            break
        counts = [int(((cam == i) & rec.hasX[trk]).sum()) for i in cand]
        best = cand[int(np.argmax(counts))]
        if max(counts) < config.min_pnp_points:
            break
        if _register(rec, best, cam, trk, uv, config):
            _triangulate(rec, cam, trk, uv, config)
            if rec.reg.sum() >= last_ba + max(4, last_ba // 2):
                _bundle_adjust(rec, cam, trk, uv, config, max(3, nfev // 3), False)
                last_ba = int(rec.reg.sum())
        else:
            failed.add(best)
    _bundle_adjust(rec, cam, trk, uv, config, nfev, False)
    return rec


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
        rel = _rotvec(ra.T @ rb)
        out[t, :3, :3] = ra @ _rodrigues((s * rel)[None])[0]
        out[t, :3, 3] = (1 - s) * c2w_known[a, :3, 3] + s * c2w_known[b, :3, 3]
    return out


def _rotation_only(feats: list, kf: np.ndarray, size: tuple[int, int], config: CameraConfig,
                   notes: list[str]) -> tuple[np.ndarray, float]:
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
        w2c.append(_project_rotation(m) @ w2c[-1])
    return np.stack([r.T for r in w2c]), f


def _subset(cam, trk, uv, pairs: dict, keep: np.ndarray):
    """Observations and pairs restricted to keyframes ``keep`` (sorted indices), renumbered."""
    remap = np.full(int(cam.max()) + 1 if len(cam) else 1, -1)
    remap[keep] = np.arange(len(keep))
    sel = remap[cam] >= 0
    c, t, u = remap[cam[sel]], trk[sel], uv[sel]
    cnt = np.bincount(t, minlength=int(trk.max()) + 1 if len(trk) else 1)
    ok = cnt[t] >= 2
    c, t, u = c[ok], t[ok], u[ok]
    _, t = np.unique(t, return_inverse=True)
    sp = {(int(remap[a]), int(remap[b])): v for (a, b), v in pairs.items() if remap[a] >= 0 and remap[b] >= 0}
    return c, t.ravel(), u, int(t.max()) + 1 if len(t) else 0, sp


def _init_pairs(pairs: dict, config: CameraConfig, n: int = 8) -> list:
    """Up to n verified pairs with parallax, best first by inliers x parallax (capped at 10 px)."""
    inf = {p: v for p, v in pairs.items() if v[1] >= config.min_parallax_px}
    return sorted(inf, key=lambda p: -len(inf[p][0]) * min(inf[p][1], 10.0))[:n]


def _solve_focal_and_poses(cam, trk, uv, pairs: dict, n_kf: int, n_tracks: int, size: tuple[int, int],
                           config: CameraConfig, notes: list[str]) -> _Recon | None:
    """Focal search, then the full reconstruction and its refinement (see :func:`builtin`)."""
    width, height = size
    side = max(width, height)
    f_prior = config.focal_prior * side
    step = max(1, int(math.ceil(n_kf / max(config.search_keyframes, 3))))
    sub = np.arange(0, n_kf, step)
    sc, st, su, snt, sp = _subset(cam, trk, uv, pairs, sub)
    s_init = _init_pairs(sp, config)
    if not s_init:
        sub, sc, st, su, snt, sp = np.arange(n_kf), cam, trk, uv, n_tracks, pairs
        s_init = _init_pairs(sp, config)
    cands = sorted(set(np.geomspace(config.focal_min, config.focal_max, config.focal_steps) * side) | {f_prior})
    tried = []
    for f in cands:
        r = _reconstruct(float(f), len(sub), snt, sc, st, su, sp, s_init, size, config, config.search_iterations)
        if r is None or r.reg.sum() < 2:
            continue
        use = r.reg[sc] & r.hasX[st]
        med = float(np.median(r.residuals(sc[use], st[use], su[use]))) if use.any() else math.inf
        tried.append((int(r.reg.sum()), med, float(f)))
    if not tried:
        return None
    most = max(t[0] for t in tried)
    ok = [t for t in tried if t[0] >= 0.9 * most and math.isfinite(t[1])]
    if not ok:
        return None
    best = min(ok, key=lambda t: t[1])
    at_prior = [t for t in ok if t[2] == f_prior]
    f0 = best[2]
    if at_prior and at_prior[0][1] <= (1.0 + config.focal_tolerance) * best[1]:
        f0 = f_prior
    notes.append("focal search (median px error at " + ", ".join(f"{t[2]:.0f}:{t[1]:.3f}" for t in tried)
                 + f"): start at {f0:.1f} px")
    init = _init_pairs(pairs, config)
    rec = _reconstruct(f0, n_kf, n_tracks, cam, trk, uv, pairs, init, size, config, config.search_iterations)
    if rec is None or rec.reg.sum() < 2:
        return None
    free = config.focal_prior_sigma > 0
    for rnd in range(2):
        use = rec.reg[cam] & rec.hasX[trk]
        err = rec.residuals(cam, trk, uv)
        if rnd == 1:  # one outlier rejection, then re-adjust
            keep = ~(use & ~(err < 4.0 * config.huber_px))
            cam, trk, uv = cam[keep], trk[keep], uv[keep]
            nobs = np.bincount(trk[rec.reg[cam]], minlength=n_tracks)
            rec.hasX &= nobs >= 2
            use = rec.reg[cam] & rec.hasX[trk]
            err = rec.residuals(cam, trk, uv)
        sig2 = float(np.mean(np.minimum(err[use], config.huber_px) ** 2)) if use.any() else 1.0
        weight = use.sum() * sig2 / max(config.focal_prior_sigma, MIN_FOV) ** 2
        _bundle_adjust(rec, cam, trk, uv, config, config.ba_iterations if rnd == 0 else max(1, config.ba_iterations // 2),
                       free, (f0, weight))
    return rec


def builtin(frames: np.ndarray, masks: np.ndarray, config: CameraConfig = CameraConfig()) -> Cameras:
    """Cameras from the background alone, then smoke points from the masks.

    frames (T,H,W,3) float RGB in [0,1]; masks (T,H',W') soft in [0,1] (resized to H,W).
    1. Keyframes (at most ``max_keyframes``, evenly spaced); SIFT on the background (outside
       the dilated smoke masks, frames upscaled to ``feature_size``); mutual ratio-test
       matches with the next ``match_window`` keyframes, verified by a fundamental matrix.
    2. Pairs whose matches a homography explains (parallax < ``min_parallax_px``) carry no
       baseline; when none has a baseline the motion is a pure rotation (or none): fallback
       with rotations from homographies, every centre at one point, the points from the
       single-view silhouette at unit depth (``strict`` raises ValueError instead).
    3. Focal: incremental SfM (essential matrix on a pair whose E keeps 90% of its matches,
       PnP, triangulation, periodic fixed-focal bundle adjustment) on ``search_keyframes``
       keyframes for ``focal_steps`` log-spaced focals and the prior ``focal_prior``; the
       prior is kept unless a focal registering as many keyframes has a median error lower by
       more than ``focal_tolerance``. Then the full reconstruction at that focal and a bundle
       adjustment (Levenberg-Marquardt + Schur, Huber) over focal + poses + points with a
       log-normal focal prior (``focal_prior_sigma``, weighted like the whole data term at one
       sigma), one outlier rejection, a second adjustment. Orbits fixating the smoke are
       nearly critical for self-calibration: there the focal stays close to the prior (on the
       synthetic scenes the data alone drifts to +9%).
    4. Non-keyframes (and keyframes that failed to register) are interpolated (slerp).
    5. Points: the smoke of the first frame with a mask, its axis depth triangulated per row
       from the masks of up to ``axis_views`` frames, filled as a body of revolution, checked
       against the other masks, voxel downsampled (:func:`_points_from_views`); then the
       normalised world (module docstring).
    """
    _check_config(config)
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
    smoke = _resize_masks(masks, height, width) > config.mask_threshold
    n_kf = min(t_n, max(3, config.max_keyframes))
    kf = np.unique(np.round(np.linspace(0, t_n - 1, n_kf)).astype(int))
    n_kf = len(kf)
    sift = cv2.SIFT_create(nfeatures=config.sift_features, contrastThreshold=config.sift_contrast)
    feats = [_detect(frames[t], smoke[t], config, sift) for t in kf]
    pairs: dict = {}
    for a in range(n_kf):
        for b in range(a + 1, min(n_kf, a + 1 + config.match_window)):
            m = _mutual_matches(feats[a][1], feats[b][1], config.ratio_test)
            if len(m) < config.min_matches:
                continue
            p1, p2 = feats[a][0][m[:, 0]], feats[b][0][m[:, 1]]
            inl, parallax = _verify_pair(p1, p2, config)
            if inl is None:
                continue
            pairs[(a, b)] = (m[inl], parallax, p1[inl], p2[inl])
    cam, trk, uv, n_tracks = _tracks(feats, pairs)
    if n_tracks > config.max_tracks:
        length = np.bincount(trk)
        keep_t = np.argsort(-length, kind="stable")[: config.max_tracks]
        sel = np.isin(trk, keep_t)
        remap = np.full(n_tracks, -1)
        remap[np.sort(keep_t)] = np.arange(len(keep_t))
        cam, trk, uv, n_tracks = cam[sel], remap[trk[sel]], uv[sel], len(keep_t)
    informative = {p: v for p, v in pairs.items() if v[1] >= config.min_parallax_px}
    notes.append(f"{n_kf} keyframes, {len(pairs)} verified pairs ({len(informative)} with parallax), {n_tracks} tracks")

    rec = None
    side = max(width, height)
    if informative:
        rec = _solve_focal_and_poses(cam, trk, uv, pairs, n_kf, n_tracks, (width, height), config, notes)
    if rec is not None:
        use = rec.reg[cam] & rec.hasX[trk]
        err = rec.residuals(cam[use], trk[use], uv[use])
        notes.append(f"bundle adjustment: focal {rec.f:.1f} px ({rec.f / side:.3f} x max(W,H)), "
                     f"{int(rec.reg.sum())}/{n_kf} keyframes, {int(rec.hasX.sum())} points, "
                     f"median error {float(np.median(err)):.2f} px")
        finite = np.all(np.isfinite(rec.R)) and np.all(np.isfinite(rec.t)) and math.isfinite(rec.f)
        centres = -np.einsum("nji,nj->ni", rec.R[rec.reg], rec.t[rec.reg])
        depth = np.median(np.linalg.norm(rec.X[rec.hasX] - centres.mean(0), axis=1)) if rec.hasX.any() else 0.0
        spread = float(np.linalg.norm(centres - centres.mean(0), axis=1).max())
        f_ok = 0.5 * config.focal_min * side < rec.f < 2.0 * config.focal_max * side
        if not finite or spread < 1e-3 * max(depth, MIN_DEPTH) or not f_ok:
            notes.append("reconstruction degenerate (no baseline or focal out of range)")
            rec = None
    degenerate = rec is None
    if degenerate:
        if config.strict:
            raise ValueError("builtin: degenerate camera motion (pure rotation, static camera or too few "
                             "background matches); no baseline to triangulate the smoke")
        notes.append("no baseline (pure rotation, static camera or too few matches): rotation-only fallback")
        r_c2w, f = _rotation_only(feats, kf, (width, height), config, notes)
        c2w_cv = np.tile(np.eye(4), (n_kf, 1, 1))
        c2w_cv[:, :3, :3] = r_c2w
        known = kf
    else:
        f = rec.f
        reg = np.nonzero(rec.reg)[0]
        c2w_cv = np.tile(np.eye(4), (len(reg), 1, 1))
        c2w_cv[:, :3, :3] = np.swapaxes(rec.R[reg], 1, 2)
        c2w_cv[:, :3, 3] = -np.einsum("nji,nj->ni", rec.R[reg], rec.t[reg])
        known = kf[reg]
        if len(reg) < n_kf:
            notes.append(f"{n_kf - len(reg)} keyframes not registered: interpolated")
    c2w_cv = _interpolate_poses(known, c2w_cv, t_n)
    if len(known) < t_n:
        notes.append(f"{t_n - len(known)} frames interpolated between keyframes")
    c2w = opencv_to_opengl(c2w_cv)
    k = np.tile(intrinsics(f, f, width / 2.0, height / 2.0), (t_n, 1, 1))
    pcfg = config
    if degenerate:
        pcfg = _replace(config, single_view_depth=config.single_view_depth or 1.0)
    found, n2 = _points_from_views(c2w, k, smoke, pcfg, world_origin_hint=False)
    notes += n2
    points = _fill_points(found, config, notes, "builtin")
    c2w, points, sim, n3 = normalise_world(c2w, points, config.level_world)
    return Cameras(c2w, k, points, width, height, "builtin", notes + n3, sim)


def _replace(config: CameraConfig, **kw) -> CameraConfig:
    from dataclasses import replace

    return replace(config, **kw)
