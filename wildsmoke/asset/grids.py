"""The asset's grids: density from the visual particles, velocity from the physical ones (paper Sec. 3.5).

Grid layout: ``(X, Y, Z)`` cells of edge ``voxel`` (world units); cell ``(i, j, k)`` has its
centre at ``origin + (i + 0.5, j + 0.5, k + 0.5) * voxel``; y is up. One grid for all
frames, bounded by the visible visual particles of every frame (their centres between the
0.5% and 99.5% quantiles per axis, padded by their 3-sigma extent: stray floaters fall outside).

- density ``rho(x) = sum_i o_i phi_i(x)``, ``phi_i`` the unnormalised anisotropic Gaussian of
  visual particle i (peak 1; units: opacity per particle, summed);
- velocity ``V(x) = sum_j phi'_j(x) u_j / (sum_j phi'_j(x) + 1e-8)``, ``phi'_j`` an isotropic
  Gaussian of the physical particles' render std-dev centred at physical particle j.
Each kernel is evaluated in a window of at most ``2 WINDOW_HALF_CELLS + 1`` cells a side
around its centre (3 sigma, capped: a Gaussian wider than the cap is truncated).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import torch

from wildsmoke.core.device import torch_threads
from wildsmoke.render.splat.projection import quat_to_rotmat
from wildsmoke.settings import check_settings, setting

# Paper: V = sum phi' u / (sum phi' + 1e-8).
VELOCITY_EPS = 1e-8
# Particles below this opacity are invisible (they do not stretch the grid's bounds).
VISIBLE_OPACITY = 1.0 / 255.0
KERNEL_SIGMAS = 3.0  # kernel support and bounds padding, in std-devs
WINDOW_HALF_CELLS = 12  # cap of a kernel's window half-width, cells
# Quantile of the particles' largest std-dev used to pad the bounds (a few huge Gaussians
# must not blow the grid up).
PAD_QUANTILE = 0.95
# The bounds hold the visible particles' centres between these per-axis quantiles of each frame:
# a few stray particles (floaters far from the smoke) must not spend the grid's resolution.
BOUND_QUANTILES = (0.005, 0.995)
CHUNK = 256  # particles per vectorised chunk (memory: CHUNK x window^3 floats)


def grid_bounds(frames: list[dict[str, np.ndarray]], resolution: int) -> tuple[np.ndarray, float, tuple[int, int, int]]:
    """Origin (3,), voxel edge and shape of one grid holding every frame's visible visual particles.

    ``resolution`` cells along the longest axis. A set with no visible particle gets a unit
    cube around the origin.
    """
    lows, highs, pads = [], [], []
    for f in frames:
        seen = f["opacities"] > VISIBLE_OPACITY
        if seen.any():
            lows.append(np.quantile(f["positions"][seen], BOUND_QUANTILES[0], axis=0))
            highs.append(np.quantile(f["positions"][seen], BOUND_QUANTILES[1], axis=0))
            pads.append(np.quantile(f["scales"][seen].max(axis=1), PAD_QUANTILE))
    if not lows:
        lo, hi = np.full(3, -0.5), np.full(3, 0.5)
    else:
        pad = KERNEL_SIGMAS * float(max(pads))
        lo, hi = np.min(lows, axis=0) - pad, np.max(highs, axis=0) + pad
    extent = hi - lo
    voxel = float(extent.max()) / resolution
    voxel = max(voxel, 1e-6)  # a single point still gets a finite cell
    shape = tuple(int(max(1, math.ceil(e / voxel))) for e in extent)
    return lo.astype(np.float32), voxel, shape


def _splat(
    centres: np.ndarray,
    inverse_cov: torch.Tensor,
    values: torch.Tensor,
    sigma_max: torch.Tensor,
    origin: np.ndarray,
    voxel: float,
    shape: tuple[int, int, int],
) -> torch.Tensor:
    """sum_i values_i exp(-0.5 d^T inverse_cov_i d) on the grid; values (N, C). Returns (X*Y*Z, C) float64.

    Particles are taken in chunks of similar size (sorted by ``sigma_max``), each chunk with the
    window its largest kernel needs, so small Gaussians cost small windows.
    """
    n, channels = values.shape
    out = torch.zeros(int(np.prod(shape)), channels, dtype=torch.float64)
    if n == 0:
        return out
    order = torch.argsort(sigma_max)
    p = torch.as_tensor(centres, dtype=torch.float32)[order]
    inverse_cov, values, sigma_max = inverse_cov[order].float(), values[order].float(), sigma_max[order]
    lo = torch.as_tensor(origin, dtype=torch.float32)
    cell = torch.floor((p - lo) / voxel).long()  # (N,3)
    dims = torch.tensor(shape)
    for s in range(0, n, CHUNK):
        half = int(min(WINDOW_HALF_CELLS, max(1, math.ceil(KERNEL_SIGMAS * float(sigma_max[s : s + CHUNK].max()) / voxel))))
        r = torch.arange(-half, half + 1)
        offsets = torch.stack(torch.meshgrid(r, r, r, indexing="ij"), dim=-1).reshape(-1, 3)  # (W,3)
        idx = cell[s : s + CHUNK, None, :] + offsets[None]  # (n,W,3)
        inside = ((idx >= 0) & (idx < dims)).all(dim=-1)
        d = lo + (idx.float() + 0.5) * voxel - p[s : s + CHUNK, None, :]
        q = torch.einsum("nwi,nij,nwj->nw", d, inverse_cov[s : s + CHUNK], d)
        weight = torch.exp(-0.5 * q) * inside
        flat = (idx[..., 0] * shape[1] + idx[..., 1]) * shape[2] + idx[..., 2]
        flat = torch.where(inside, flat, torch.zeros_like(flat))
        contrib = weight[..., None] * values[s : s + CHUNK, None, :]
        out.index_add_(0, flat.reshape(-1), contrib.reshape(-1, channels).double())
    return out


# Scales are floored here before the covariance is inverted (world units).
SCALE_FLOOR = 1e-6


def density_grid(frame: dict[str, np.ndarray], origin: np.ndarray, voxel: float, shape: tuple[int, int, int]) -> np.ndarray:
    """(X,Y,Z) float32 density ``sum_i o_i phi_i`` of one frame's visual particles."""
    scales = torch.as_tensor(frame["scales"], dtype=torch.float64).clamp_min(SCALE_FLOOR)
    rot = quat_to_rotmat(torch.as_tensor(frame["rotations"], dtype=torch.float64))
    inverse_cov = rot @ torch.diag_embed(scales**-2) @ rot.transpose(1, 2)
    values = torch.as_tensor(frame["opacities"], dtype=torch.float64)[:, None]
    out = _splat(frame["positions"], inverse_cov, values, scales.max(dim=1).values, origin, voxel, shape)
    return out.reshape(shape).float().numpy()


def velocity_grid(
    positions: np.ndarray, velocities: np.ndarray, sigma: float, origin: np.ndarray, voxel: float, shape: tuple[int, int, int]
) -> np.ndarray:
    """(X,Y,Z,3) float32 velocity ``sum phi' u / (sum phi' + 1e-8)`` of physical particles (M,3)."""
    n = len(positions)
    sigma = max(float(sigma), SCALE_FLOOR)
    inverse_cov = torch.eye(3, dtype=torch.float64).expand(n, 3, 3) / sigma**2
    values = torch.cat([torch.as_tensor(velocities, dtype=torch.float64), torch.ones(n, 1, dtype=torch.float64)], dim=1)
    out = _splat(positions, inverse_cov, values, torch.full((max(n, 1),), sigma), origin, voxel, shape)
    velocity = out[:, :3] / (out[:, 3:] + VELOCITY_EPS)
    return velocity.reshape(*shape, 3).float().numpy()


def asset_grids(
    frames: list[dict[str, np.ndarray]],
    particle_positions: np.ndarray,
    particle_velocities: np.ndarray,
    render_scale: float,
    resolution: int,
    progress: Callable[[int], object] | None = None,
    workers: int = 1,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """The asset's density (T,X,Y,Z) and velocity (T,X,Y,Z,3) grids on one box, its origin (3,) and voxel size.

    frames: the visual Gaussians of each frame; particle_* (T,M,3) the physical particles (world
    units, per second); render_scale: their kernel radius; resolution: cells on the box's long side.
    ``workers`` frames are splatted side by side, each on one torch thread (torch releases the GIL):
    the same grids for any number.
    """
    origin, voxel, shape = grid_bounds(frames, resolution)
    density = np.zeros((len(frames), *shape), np.float32)
    velocity = np.zeros((len(frames), *shape, 3), np.float32)

    def splat_frame(t: int) -> None:
        density[t] = density_grid(frames[t], origin, voxel, shape)
        velocity[t] = velocity_grid(particle_positions[t], particle_velocities[t], render_scale, origin, voxel, shape)

    with torch_threads(1), ThreadPoolExecutor(max(1, workers)) as pool:
        for _ in pool.map(splat_frame, range(len(frames))):
            if progress is not None:
                progress(1)
    return density, velocity, origin, voxel


def world_buoyancy(pbf_buoyancy: float, world_scale: float, pbf_dt: float, fps: float) -> float:
    """PBF's learned buoyancy in world units / s^2: PBF steps one video frame in ``pbf_dt`` of its own seconds.

    Its acceleration over its ``world_scale`` (PBF units per world unit) scales by (pbf_dt fps)^2 in real seconds.
    """
    if not world_scale > 0.0:
        raise ValueError(f"world_buoyancy: world_scale must be > 0 PBF units per world unit, got {world_scale}")
    return pbf_buoyancy / world_scale * (pbf_dt * fps) ** 2


def density_projections(density: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Density (T,X,Y,Z) summed along z, seen from the front (T,Y,X), y up, and along y, from the top (T,Z,X)."""
    return density.sum(axis=3).transpose(0, 2, 1)[:, ::-1], density.sum(axis=2).transpose(0, 2, 1)


@dataclass(frozen=True)
class AssetConfig:
    """The asset stage's settings (``asset:`` in the config)."""

    grid_resolution: int = setting(64, "grid cells along the longest axis of the asset's box", minimum=4, maximum=512)

    def __post_init__(self):
        check_settings(self)
