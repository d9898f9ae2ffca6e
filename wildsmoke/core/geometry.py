"""Camera geometry shared by every phase: rotations, intrinsics, projection and rays. Pure numpy.

Convention (every stage): ``c2w (4,4)`` camera-to-world in OpenGL (x right, y up, the camera
looks along -z); ``K (3,3)`` in pixels, pixel ``(col j, row i)`` covering ``[j, j+1) x [i, i+1)``.
A world point ``X`` projects by ``x_c = R^T (X - C)``, ``u = fx x_c/(-z_c) + cx``,
``v = cy - fy y_c/(-z_c)``. ``F_FLIP`` turns DUSt3R's OpenCV cameras into this convention.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

# ---------------------------------------------------------------------------------------------
# Numerical guards (each used at the line it protects).
# ---------------------------------------------------------------------------------------------
# Floor for the length of a vector before it is normalised (directions, axes, quaternion-free
# rotation vectors). Vectors shorter than this are treated as zero.
NORM_FLOOR = 1e-12

# Points closer to the camera plane than this (in the units of the camera's world) are treated
# as behind the camera: no perspective division by a smaller depth.
MIN_DEPTH = 1e-6

# Rotation angle (rad) under which Rodrigues' formula uses its Taylor expansion.
SMALL_ANGLE = 1e-8

# Smallest eigenvalue (per ray, of sum(I - d d^T)) for the closest point to a bundle of rays
# to be well defined: rays spread over less than ~1 deg are treated as parallel.
RAY_MIN_EIGENVALUE = 3e-4

# Floor for the weights of a weighted mean (empty masks, zero densities).
WEIGHT_FLOOR = 1e-12

# Floor for variances in the similarity (Umeyama) alignment.
VARIANCE_FLOOR = 1e-18

# Smallest focal length (px) accepted anywhere.
MIN_FOCAL_PX = 1e-3

# Floor for the number of items a sum is divided by (empty selections give 0, not NaN).
MIN_COUNT = 1

# DUSt3R (OpenCV) -> OpenGL, world y up: C_gl = F C_cv F, x' = diag(1,-1,-1) x.
F_FLIP = np.diag([1.0, -1.0, -1.0, 1.0])

POINT_FLIP = np.diag(F_FLIP)[:3]  # the same flip for points: x' = x * POINT_FLIP


# ---------------------------------------------------------------------------------------------
# Small geometry helpers
# ---------------------------------------------------------------------------------------------
def unit(v: np.ndarray) -> np.ndarray:
    """Normalise along the last axis; vectors shorter than NORM_FLOOR stay (near) zero."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, NORM_FLOOR)


def rotation_angle_deg(r: np.ndarray) -> np.ndarray:
    """Angle (deg) of rotation matrices (...,3,3)."""
    cos = (np.trace(r, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def rodrigues(rvec: np.ndarray) -> np.ndarray:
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


def rotation_vector(r: np.ndarray) -> np.ndarray:
    """Rotation matrix (3,3) -> rotation vector (3,) (cv2.Rodrigues)."""
    return cv2.Rodrigues(np.asarray(r, np.float64))[0].ravel()


def nearest_rotation(m: np.ndarray) -> np.ndarray:
    """Closest rotation (3,3) to a matrix, by SVD."""
    u, _, vt = np.linalg.svd(m)
    d = np.sign(np.linalg.det(u @ vt)) or 1.0
    return u @ np.diag([1.0, 1.0, d]) @ vt


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Smallest rotation (3,3) taking unit vector a to unit vector b."""
    a, b = unit(a), unit(b)
    v = np.cross(a, b)
    s = np.linalg.norm(v)
    c = float(np.dot(a, b))
    if s < SMALL_ANGLE:
        if c > 0:
            return np.eye(3)
        # opposite: turn by pi about any axis perpendicular to a
        axis = unit(np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0]))
        return 2.0 * np.outer(axis, axis) - np.eye(3)
    return rodrigues((v / max(s, NORM_FLOOR) * math.atan2(s, c))[None])[0]


def intrinsics(fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    """3x3 pinhole matrix."""
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def scale_intrinsics(k: np.ndarray, source: tuple[int, int], size: tuple[int, int]) -> np.ndarray:
    """K (...,3,3) px of frames (H,W) ``source`` for the same cameras at (H',W') ``size``: the first
    two rows scaled by W'/W and H'/H (pixel centres at ``j + 0.5``, so the scale is exact); a copy, k's dtype."""
    scaled = np.array(k, copy=True)
    scaled[..., :2, :] *= np.array([size[1] / source[1], size[0] / source[0]], scaled.dtype)[:, None]
    return scaled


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


def pixel_indices(
    points: np.ndarray, c2w: np.ndarray, k: np.ndarray, height: int, width: int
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
    return np.stack(
        [(uv[:, 0] - k[0, 2]) / max(k[0, 0], MIN_FOCAL_PX), (k[1, 2] - uv[:, 1]) / max(k[1, 1], MIN_FOCAL_PX), -np.ones(len(uv))],
        axis=1,
    )


def lift_gl(uv: np.ndarray, depth: np.ndarray, c2w: np.ndarray, k: np.ndarray) -> np.ndarray:
    """World points (N,3) of pixels uv (N,2) at ``depth (N,)`` along one OpenGL camera's view axis.

    The inverse of :func:`project_gl`.
    """
    return (view_rays(k, uv) * depth[:, None]) @ c2w[:3, :3].T + c2w[:3, 3]


def camera_rays_gl(c2w: np.ndarray, k: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """World directions (N,3), unit, of the rays through pixels uv (N,2) of one OpenGL camera."""
    return unit(view_rays(k, uv) @ c2w[:3, :3].T)


def closest_point_to_rays(origins: np.ndarray, dirs: np.ndarray, weights: np.ndarray | None = None):
    """Least-squares point nearest to rays (N,3)+(N,3): (point (3,) or None when the rays are
    (nearly) parallel, smallest eigenvalue per ray)."""
    w = np.ones(len(origins)) if weights is None else np.asarray(weights, float)
    dirs = unit(dirs)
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
