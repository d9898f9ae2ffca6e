"""Emission-absorption ray marching of a density grid, top-lit (the ground truth's renderer).

Density (X,Y,Z) cells of ``voxel`` world units from ``grid_lo``; ``sigma_scale`` turns density
into extinction per world unit. Used by the synthetic scenes, the views' scores and the
simulation previews. Pure torch / numpy.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from wildsmoke.core.geometry import camera_rays_gl, pixel_centres

# Ray-direction components smaller than this are treated as parallel to a box face.
DIRECTION_FLOOR = 1e-12

# A density with no column deeper than this (world units x density) is given this depth instead.
COLUMN_DEPTH_FLOOR = 1e-8

# Rays x samples per chunk of the ray marcher: bounds its memory to about 200 MB.
MARCH_CHUNK = 1 << 21

# Shading of render_density, fitted on dev_light's input frames (see fit_shading): emission per
# unit optical depth = SHADING_AMBIENT + SHADING_LIGHT * (transmittance to the top of the grid).
SHADING_LIGHT = 0.350

SHADING_AMBIENT = 0.600


# ---------------------------------------------------------------------------------------------
# Ground-truth renderer
# ---------------------------------------------------------------------------------------------
def column_extinction(density: np.ndarray, voxel: float, optical_depth: float, axis: int) -> float:
    """Extinction per unit density (1 / world unit) that makes the densest column of ``density`` (X,Y,Z) along
    grid ``axis`` ``optical_depth`` deep (cells of ``voxel`` world units, summed in density's own dtype; an empty
    density as COLUMN_DEPTH_FLOOR deep)."""
    column = float(np.asarray(density).sum(axis=axis).max()) * voxel
    return optical_depth / max(column, COLUMN_DEPTH_FLOOR)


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


def sample_volume(
    volume: torch.Tensor, origin: np.ndarray, dirs: np.ndarray, t: np.ndarray, lo: np.ndarray, voxel: float, span: np.ndarray
) -> np.ndarray:
    """Trilinear samples (C,N,S) of ``volume`` (1,C,X,Y,Z) at ``origin + t dirs``, dirs (N,3), t (N,S) world units.

    Cell (i,j,k) of the volume sits at ``lo + (i,j,k) voxel`` (``lo``: the first cell's centre);
    ``span`` is the shape minus 1; zero outside the hull of the cell centres.
    """
    index = (origin + dirs[:, None, :] * t[..., None] - lo) / voxel
    grid = torch.from_numpy((2.0 * index / span - 1.0)[..., ::-1].astype(np.float32).copy())
    return (
        F.grid_sample(volume, grid.reshape(1, -1, 1, 1, 3), mode="bilinear", padding_mode="zeros", align_corners=True)[
            0, :, :, 0, 0
        ]
        .numpy()
        .reshape(-1, *t.shape)
    )


def render_density(
    density: np.ndarray,
    grid_lo: np.ndarray,
    voxel: float,
    sigma_scale: float,
    c2w: np.ndarray,
    k: np.ndarray,
    height: int,
    width: int,
    step: float = 0.5,
    light: float = SHADING_LIGHT,
    ambient: float = SHADING_AMBIENT,
) -> tuple[np.ndarray, np.ndarray]:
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
        rays = hit[start : start + chunk]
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
