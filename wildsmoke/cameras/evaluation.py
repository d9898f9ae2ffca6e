"""Cameras against ground truth (after a similarity alignment) and a picture of the path and points."""

from __future__ import annotations

import cv2
import numpy as np
from scipy.ndimage import map_coordinates

from wildsmoke.core.geometry import NORM_FLOOR, rotation_angle_deg, umeyama

# Floor for the GT path length and the GT focal when errors are made relative to them.
RELATIVE_FLOOR = 1e-12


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
    pose_sim = umeyama(np.concatenate([c_est, c_est - c2w[:, :3, 2]]), np.concatenate([c_gt, c_gt - gt_c2w[:, :3, 2] * scale]))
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
        cv2.putText(
            img,
            "top (x, z)" if panel == 0 else "side (z, y)",
            (ox + 6, 16),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.4,
            (0.0, 0.0, 0.0),
            1,
            cv2.LINE_AA,
        )
    cv2.line(img, (size, 0), (size, size - 1), (0.0, 0.0, 0.0), 1)
    return np.clip(img, 0.0, 1.0)
