"""Buoyancy, wind and obstacles on the staggered grid (taichi kernels)."""

from dataclasses import replace

import torch

from wildsmoke.core.taichi_runtime import ti
from wildsmoke.simulate.eulerian.advection import FACE_OFFSETS
from wildsmoke.simulate.eulerian.state import Effects, SmokeState, Sphere, solver_device

# A density peak below this counts as an empty field: buoyancy is divided by
# ``max(reference_density, DENSITY_FLOOR)``.
DENSITY_FLOOR = 1e-6


# ---------------------------------------------------------------------------------------------
# Forces and obstacle
# ---------------------------------------------------------------------------------------------
@ti.kernel
def _buoyancy_kernel(v: ti.types.ndarray(dtype=ti.f32, ndim=3), density: ti.types.ndarray(dtype=ti.f32, ndim=3), scale: ti.f32):
    """v += scale * rho at each v face (rho: mean of the cells below and above, one at a wall)."""
    ny = density.shape[1]
    for i, j, k in v:
        below = density[i, ti.max(j - 1, 0), k]
        above = density[i, ti.min(j, ny - 1), k]
        v[i, j, k] += scale * 0.5 * (below + above)


@ti.kernel
def _force_kernel(
    q: ti.types.ndarray(dtype=ti.f32, ndim=3),
    ox: ti.f32,
    oy: ti.f32,
    oz: ti.f32,
    increment: ti.f32,
    cx: ti.f32,
    cy: ti.f32,
    cz: ti.f32,
    radius: ti.f32,
    local: ti.i32,
):
    """q += increment on every face, or only on faces within ``radius`` of c (``local``)."""
    for i, j, k in q:
        x = ti.math.vec3(i + ox, j + oy, k + oz)
        if local == 0 or (x - ti.math.vec3(cx, cy, cz)).norm() <= radius:
            q[i, j, k] += increment


def apply_forces(state: SmokeState, dt: float, effects: Effects) -> tuple[SmokeState, tuple[str, ...]]:
    """Buoyancy, wind and local wind, each only if ``effects`` has it; returns the passes that ran."""
    if effects.buoyancy is None and effects.wind is None and effects.local_wind is None:
        return state, ()
    u, v, w = state.u.clone(), state.v.clone(), state.w.clone()
    ran = []
    if effects.buoyancy is not None:
        scale = dt * effects.buoyancy / max(effects.reference_density, DENSITY_FLOOR)
        _buoyancy_kernel(v, state.density, scale)
        ran.append("buoyancy")
    for name, force, sphere in (("wind", effects.wind, None), ("local_wind", effects.local_wind, effects.local_wind_region)):
        if force is None:
            continue
        centre, radius = (sphere.centre, sphere.radius) if sphere is not None else ((0.0, 0.0, 0.0), 0.0)
        for axis, q in enumerate((u, v, w)):
            if force[axis] != 0.0:
                _force_kernel(q, *FACE_OFFSETS[axis], dt * force[axis], *centre, radius, int(sphere is not None))
        ran.append(name)
    return replace(state, u=u, v=v, w=w), tuple(ran)


@ti.kernel
def _sphere_mask_kernel(solid: ti.types.ndarray(dtype=ti.u8, ndim=3), cx: ti.f32, cy: ti.f32, cz: ti.f32, radius: ti.f32):
    for i, j, k in solid:
        inside = (ti.math.vec3(i + 0.5, j + 0.5, k + 0.5) - ti.math.vec3(cx, cy, cz)).norm() <= radius
        solid[i, j, k] = ti.u8(1) if inside else ti.u8(0)


@ti.kernel
def _obstacle_kernel(
    solid: ti.types.ndarray(dtype=ti.u8, ndim=3),
    density: ti.types.ndarray(dtype=ti.f32, ndim=3),
    u: ti.types.ndarray(dtype=ti.f32, ndim=3),
    v: ti.types.ndarray(dtype=ti.f32, ndim=3),
    w: ti.types.ndarray(dtype=ti.f32, ndim=3),
):
    """Zero density in solid cells and zero velocity on every face touching one (a static obstacle)."""
    nx, ny, nz = solid.shape[0], solid.shape[1], solid.shape[2]
    for i, j, k in density:
        if solid[i, j, k]:
            density[i, j, k] = 0.0
    for i, j, k in u:
        if (i > 0 and solid[ti.max(i - 1, 0), j, k]) or (i < nx and solid[ti.min(i, nx - 1), j, k]):
            u[i, j, k] = 0.0
    for i, j, k in v:
        if (j > 0 and solid[i, ti.max(j - 1, 0), k]) or (j < ny and solid[i, ti.min(j, ny - 1), k]):
            v[i, j, k] = 0.0
    for i, j, k in w:
        if (k > 0 and solid[i, j, ti.max(k - 1, 0)]) or (k < nz and solid[i, j, ti.min(k, nz - 1)]):
            w[i, j, k] = 0.0


def sphere_mask(shape: tuple[int, int, int], sphere: Sphere) -> torch.Tensor:
    """(X, Y, Z) uint8: 1 where the cell centre lies inside the sphere."""
    solid = torch.zeros(shape, dtype=torch.uint8, device=solver_device())
    _sphere_mask_kernel(solid, *sphere.centre, sphere.radius)
    return solid


def apply_obstacle(state: SmokeState, solid: torch.Tensor) -> SmokeState:
    density, u, v, w = state.density.clone(), state.u.clone(), state.v.clone(), state.w.clone()
    _obstacle_kernel(solid, density, u, v, w)
    return replace(state, density=density, u=u, v=v, w=w)
