"""The normalised world every backend ends in (see :mod:`wildsmoke.cameras.model`): up, scale, points' density.

Pure numpy: the similarity to the normalised world, and the voxel downsampling and outlier
removal that bring the initial smoke points to ``CameraConfig``'s count.
"""

from __future__ import annotations

import math

import numpy as np

from wildsmoke.cameras.model import CameraConfig
from wildsmoke.core.geometry import MIN_COUNT, NORM_FLOOR, apply_similarity, rotation_between, unit

# Mean camera-to-centre distance below which the world is not rescaled (all cameras at the
# smoke centroid: the unit is undefined, the scale is left at 1 and a note says so).
MIN_SCALE_DISTANCE = 1e-9

# Smallest voxel edge tried when downsampling, relative to the point cloud's extent.
MIN_VOXEL_FRACTION = 1e-6

# Second-smallest eigenvalue (per camera) of the scatter of camera x axes needed to level the
# world from them: about +-10 deg of spread in heading.
LEVEL_MIN_EIGENVALUE = 0.01


def world_up(c2w: np.ndarray, level: bool = True) -> tuple[np.ndarray, str]:
    """Estimate "up" (3,) from cameras (T,4,4): the unit vector perpendicular to all camera x axes
    (cameras without roll), its sign towards the cameras' mean up; or, when the x axes span
    too little or ``level`` is off, the input world's +y."""
    mean_up = unit(c2w[:, :3, 1].mean(0))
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
    rot = rotation_between(up, np.array([0.0, 1.0, 0.0]))
    fwd = rot @ (-c2w[0, :3, 2])
    horiz = np.array([fwd[0], 0.0, fwd[2]])
    if np.linalg.norm(horiz) > 1e-3:
        yaw = rotation_between(unit(horiz), np.array([0.0, 0.0, -1.0]))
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
    points: np.ndarray,
    min_points: int = 100,
    max_points: int = 300,
    target: int = 200,
    seed: int = 0,
    max_input: int = 100_000,
    min_occupancy: float = 0.0,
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


def fill_points(points: np.ndarray, config: CameraConfig, notes: list[str], what: str) -> np.ndarray:
    """Bring a point set (N,3), N >= 1, into [min_points, max_points]: downsample, or, when too
    few, add jittered copies (std = half the median spacing, or 1% of the extent)."""
    pts, _, n2 = voxel_downsample(
        points, config.min_points, config.max_points, config.target_points, config.seed, min_occupancy=config.min_occupancy
    )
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


def remove_outliers(points: np.ndarray, factor: float) -> tuple[np.ndarray, int]:
    """Drop points (N,3) farther from the median point than ``factor`` x the 90th-percentile distance."""
    if len(points) < 10:
        return points, 0
    med = np.median(points, axis=0)
    d = np.linalg.norm(points - med, axis=1)
    keep = d <= factor * max(float(np.percentile(d, 90)), NORM_FLOOR)
    return points[keep], int((~keep).sum())
