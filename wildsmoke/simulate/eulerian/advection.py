"""Advection on the staggered grid (taichi): semi-Lagrangian or MacCormack with a limiter; closed walls."""

from dataclasses import replace

import torch

from wildsmoke.core.taichi_runtime import ti
from wildsmoke.simulate.eulerian.state import SmokeState, SolverConfig

# ---------------------------------------------------------------------------------------------
# Numerical guards (each used at the line it protects).
# ---------------------------------------------------------------------------------------------
# Sample positions are clamped to this many cells outside the grid before ``floor`` and the int
# conversion: a blown-up velocity cannot overflow an index, and the ghost values beyond one cell
# are all alike anyway.
SAMPLE_MARGIN = 2.0

FACE_OFFSETS = ((0.0, 0.5, 0.5), (0.5, 0.0, 0.5), (0.5, 0.5, 0.0))  # position of index (0,0,0) of u, v, w

CENTRE_OFFSET = (0.5, 0.5, 0.5)


# ---------------------------------------------------------------------------------------------
# Sampling
# ---------------------------------------------------------------------------------------------
@ti.func
def _fetch(q: ti.template(), i: int, j: int, k: int, ghost_zero: int) -> ti.f32:
    """q[i, j, k]; outside the array 0 (``ghost_zero``) or the nearest value (zero-gradient)."""
    nx, ny, nz = q.shape[0], q.shape[1], q.shape[2]
    out = ti.f32(0.0)
    if 0 <= i < nx and 0 <= j < ny and 0 <= k < nz:
        out = q[i, j, k]
    elif ghost_zero == 0:
        out = q[ti.math.clamp(i, 0, nx - 1), ti.math.clamp(j, 0, ny - 1), ti.math.clamp(k, 0, nz - 1)]
    return out


@ti.func
def _corner(q: ti.template(), p: ti.math.vec3):
    nx, ny, nz = q.shape[0], q.shape[1], q.shape[2]
    lo = ti.math.vec3(-SAMPLE_MARGIN, -SAMPLE_MARGIN, -SAMPLE_MARGIN)
    hi = ti.math.vec3(nx - 1 + SAMPLE_MARGIN, ny - 1 + SAMPLE_MARGIN, nz - 1 + SAMPLE_MARGIN)
    pc = ti.math.clamp(p, lo, hi)
    base = ti.floor(pc)
    return ti.cast(base, ti.i32), pc - base


@ti.func
def _sample(q: ti.template(), p: ti.math.vec3, ghost_zero: int) -> ti.f32:
    """Trilinear value of q at continuous index ``p`` (the field's own index space)."""
    b, f = _corner(q, p)
    out = ti.f32(0.0)
    for di, dj, dk in ti.static(ti.ndrange(2, 2, 2)):
        weight = (f[0] if di else 1.0 - f[0]) * (f[1] if dj else 1.0 - f[1]) * (f[2] if dk else 1.0 - f[2])
        out += weight * _fetch(q, b[0] + di, b[1] + dj, b[2] + dk, ghost_zero)
    return out


@ti.func
def _range(q: ti.template(), p: ti.math.vec3, ghost_zero: int):
    """Min and max of the 8 values the trilinear sample at ``p`` mixes."""
    b, _ = _corner(q, p)
    lo = ti.f32(3.0e38)
    hi = ti.f32(-3.0e38)
    for di, dj, dk in ti.static(ti.ndrange(2, 2, 2)):
        value = _fetch(q, b[0] + di, b[1] + dj, b[2] + dk, ghost_zero)
        lo = ti.min(lo, value)
        hi = ti.max(hi, value)
    return lo, hi


@ti.func
def _velocity(u: ti.template(), v: ti.template(), w: ti.template(), x: ti.math.vec3, ghost_zero: int):
    return ti.math.vec3(
        _sample(u, x - ti.math.vec3(FACE_OFFSETS[0]), ghost_zero),
        _sample(v, x - ti.math.vec3(FACE_OFFSETS[1]), ghost_zero),
        _sample(w, x - ti.math.vec3(FACE_OFFSETS[2]), ghost_zero),
    )


# ---------------------------------------------------------------------------------------------
# Advection
# ---------------------------------------------------------------------------------------------
@ti.kernel
def _velocity_kernel(
    u: ti.types.ndarray(dtype=ti.f32, ndim=3),
    v: ti.types.ndarray(dtype=ti.f32, ndim=3),
    w: ti.types.ndarray(dtype=ti.f32, ndim=3),
    vel: ti.types.ndarray(dtype=ti.f32, ndim=4),
    ox: ti.f32,
    oy: ti.f32,
    oz: ti.f32,
    ghost_vel: ti.i32,
):
    """vel[I] = the velocity at the position of index I of a field with offset o (sampled once, used thrice)."""
    offset = ti.math.vec3(ox, oy, oz)
    for i, j, k in ti.ndrange(vel.shape[0], vel.shape[1], vel.shape[2]):
        value = _velocity(u, v, w, ti.math.vec3(i, j, k) + offset, ghost_vel)
        for c in ti.static(range(3)):
            vel[i, j, k, c] = value[c]


@ti.kernel
def _trace_kernel(
    src: ti.types.ndarray(dtype=ti.f32, ndim=3),
    vel: ti.types.ndarray(dtype=ti.f32, ndim=4),
    out: ti.types.ndarray(dtype=ti.f32, ndim=3),
    signed_dt: ti.f32,
    ghost_src: ti.i32,
):
    """out[I] = src at ``I + signed_dt * vel[I]`` (in the field's own index space)."""
    for i, j, k in out:
        p = ti.math.vec3(i, j, k) + signed_dt * ti.math.vec3(vel[i, j, k, 0], vel[i, j, k, 1], vel[i, j, k, 2])
        out[i, j, k] = _sample(src, p, ghost_src)


@ti.kernel
def _maccormack_kernel(
    q: ti.types.ndarray(dtype=ti.f32, ndim=3),
    forward: ti.types.ndarray(dtype=ti.f32, ndim=3),
    back: ti.types.ndarray(dtype=ti.f32, ndim=3),
    vel: ti.types.ndarray(dtype=ti.f32, ndim=4),
    out: ti.types.ndarray(dtype=ti.f32, ndim=3),
    dt: ti.f32,
    ghost_q: ti.i32,
    clamp: ti.i32,
):
    """out = forward + (q - back) / 2, limited by the range of q at the back-traced point."""
    for i, j, k in out:
        p = ti.math.vec3(i, j, k) - dt * ti.math.vec3(vel[i, j, k, 0], vel[i, j, k, 1], vel[i, j, k, 2])
        lo, hi = _range(q, p, ghost_q)
        corrected = forward[i, j, k] + 0.5 * (q[i, j, k] - back[i, j, k])
        if clamp:
            corrected = ti.math.clamp(corrected, lo, hi)
        elif corrected < lo or corrected > hi:
            corrected = forward[i, j, k]
        out[i, j, k] = corrected


def _advect_field(
    q: torch.Tensor, u, v, w, dt: float, offset, ghost_q: int, ghost_vel: int, advection: str, config: SolverConfig
) -> torch.Tensor:
    vel = torch.empty((*q.shape, 3), dtype=q.dtype, device=q.device)
    _velocity_kernel(u, v, w, vel, *offset, ghost_vel)
    forward = torch.empty_like(q)
    _trace_kernel(q, vel, forward, -dt, ghost_q)
    if advection == "semi_lagrangian":
        return forward
    back = torch.empty_like(q)
    _trace_kernel(forward, vel, back, dt, ghost_q)
    out = torch.empty_like(q)
    _maccormack_kernel(q, forward, back, vel, out, dt, ghost_q, int(config.limiter == "clamp"))
    return out


def _ghosts(config: SolverConfig) -> tuple[int, int]:
    """(density ghost_zero, velocity ghost_zero): closed walls hold zero velocity and keep the
    density's gradient zero; open sides see clean air and a zero-gradient velocity."""
    return (1, 0) if config.boundary == "open" else (0, 1)


def advect(state: SmokeState, dt: float, config: SolverConfig) -> SmokeState:
    """Density and all three velocity components advected by the velocity at the step's start."""
    ghost_density, ghost_velocity = _ghosts(config)
    u, v, w = state.u, state.v, state.w
    density = _advect_field(state.density, u, v, w, dt, CENTRE_OFFSET, ghost_density, ghost_velocity, config.advection, config)
    faces = [
        _advect_field(q, u, v, w, dt, FACE_OFFSETS[a], ghost_velocity, ghost_velocity, config.velocity_advection, config)
        for a, q in enumerate((u, v, w))
    ]
    return replace(state, density=density, u=faces[0], v=faces[1], w=faces[2])


def close_walls(state: SmokeState) -> SmokeState:
    """Zero normal velocity on the six boundary faces (closed walls), after advection and forces."""
    u, v, w = state.u.clone(), state.v.clone(), state.w.clone()
    _closed_walls_kernel(u, v, w)
    return replace(state, u=u, v=v, w=w)


@ti.kernel
def _closed_walls_kernel(
    u: ti.types.ndarray(dtype=ti.f32, ndim=3),
    v: ti.types.ndarray(dtype=ti.f32, ndim=3),
    w: ti.types.ndarray(dtype=ti.f32, ndim=3),
):
    for i, j, k in u:
        if i == 0 or i == u.shape[0] - 1:
            u[i, j, k] = 0.0
    for i, j, k in v:
        if j == 0 or j == v.shape[1] - 1:
            v[i, j, k] = 0.0
    for i, j, k in w:
        if k == 0 or k == w.shape[2] - 1:
            w[i, j, k] = 0.0
