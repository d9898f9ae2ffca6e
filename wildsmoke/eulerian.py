"""Eulerian smoke on a staggered (MAC) grid in taichi: the simulator that edits an asset. Pure numerics.

Grid layout (lengths in cells; time in the caller's unit, "s" below: the simulate stage steps in video
frames; velocity in cells / s):

- ``density (X, Y, Z)`` and ``pressure (X, Y, Z)`` at cell centres; cell ``(i, j, k)`` has its
  centre at ``(i + 0.5, j + 0.5, k + 0.5)``, the domain is ``[0, X] x [0, Y] x [0, Z]``.
- velocity on faces: ``u (X+1, Y, Z)`` at ``(i, j + 0.5, k + 0.5)``, ``v (X, Y+1, Z)`` at
  ``(i + 0.5, j, k + 0.5)``, ``w (X, Y, Z+1)`` at ``(i + 0.5, j + 0.5, k)``. y is up.

One :func:`step` of ``dt`` (split into substeps when the CFL number exceeds ``max_cfl``):

1. advect density and each velocity component (``advection``, ``velocity_advection``) by MacCormack (Selle et al. 2008, as PhiFlow's
   ``advect.mac_cormack``): ``q^ = SL(q, -dt)``, ``q~ = SL(q^, +dt)``, ``q' = q^ + (q - q~) / 2``,
   the back-traced point and the velocity both taken at the grid point (explicit Euler). The
   limiter bounds ``q'`` by the min / max of the 8 values ``q`` interpolates at the back-traced
   point: ``limiter="revert"`` falls back to the semi-Lagrangian ``q^`` where ``q'`` leaves that
   range (Selle et al.), ``"clamp"`` clips to it (PhiFlow). ``advection="semi_lagrangian"`` uses
   ``q^`` alone.
2. forces, each only when the effects list it: buoyancy ``a = buoyancy * rho / reference_density``
   (upward, on the v faces, rho averaged from the two cells), global wind (a constant
   acceleration on every face) and local wind (the same inside a sphere).
   With ``conserve_mass`` the advected density is then scaled to the mass before the step less
   the outflow through open sides (the schemes are not conservative; see :func:`conserve_mass`).
3. obstacle (only when there is one): faces touching a solid cell get zero velocity, solid cells
   zero density.
4. pressure projection: ``A p = -div u`` with the 7-point Laplacian (``A = -L``), conjugate
   gradients preconditioned by a multigrid V-cycle (or Jacobi) from the previous step's pressure
   (warm start), stopped at
   ``|r|_2 <= max(cg_rel_tol |b|_2, cg_abs_tol)``; then ``u -= grad p`` on every face between two
   fluid cells. The pressure absorbs ``dt`` and the density of air (unit).

Boundaries (all six sides alike): ``closed`` walls have zero normal velocity on the boundary faces
(set after advection and forces),
velocity ghost values 0 (PhiFlow's ``ZERO`` extrapolation), density zero-gradient and a Neumann
pressure condition; the divergence is balanced to zero mean (the closed Poisson problem has the
constants as its null space). ``open`` sides let smoke and air through: velocity zero-gradient,
clean air (density 0) outside, and ``p = 0`` one cell outside (Dirichlet).

:mod:`wildsmoke.eulerian_reference` holds a plain numpy float64 version of each operator that the
tests compare against. All fields are float32 torch tensors (on CUDA when taichi runs there). The
gathers (advection, obstacle, forces) are taichi kernels on ``ti.types.ndarray`` arguments; the
projection is torch: on these CPUs a taichi ndarray loop took 1.4 ms for a 64^3 ``d = z + b d``
that torch does in 0.03 ms, and CG is nothing but such sweeps.
"""

import math
import warnings
from dataclasses import dataclass, field, replace

import numpy as np
import torch

from wildsmoke import taichi_runtime
from wildsmoke.taichi_runtime import ti

# ---------------------------------------------------------------------------------------------
# Numerical guards (each used at the line it protects).
# ---------------------------------------------------------------------------------------------
# Sample positions are clamped to this many cells outside the grid before ``floor`` and the int
# conversion: a blown-up velocity cannot overflow an index, and the ghost values beyond one cell
# are all alike anyway.
SAMPLE_MARGIN = 2.0
# A density peak below this counts as an empty field: buoyancy is divided by
# ``max(reference_density, DENSITY_FLOOR)``.
DENSITY_FLOOR = 1e-6
# A right-hand side (the divergence, L2 norm over the grid, cells / s) this small is zero: the
# pressure is zero, and CG is not started (its ratios would be 0 / 0).
RHS_FLOOR = 1e-20
# CG stops when the last r . M^-1 r is at or below this (cells^2 / s^2): the next direction would
# divide by it.
CG_CURVATURE_FLOOR = 1e-30
# The float32 fields resolve a residual down to about this fraction of |b| (float32 epsilon 6e-8,
# accumulated in float64): a requested tolerance below it is raised to it instead of iterating on
# rounding noise, where CG's step sizes lose all meaning.
CG_PRECISION_FLOOR = 1e-7
# Total density (cells^3 x density units) below which a field counts as empty and its mass is
# not corrected (a ratio of two near-zero sums means nothing).
MASS_FLOOR = 1e-9
# The mass correction changes the density by at most this factor a step: a larger mismatch is a
# sign of something else (an outflow estimate far off), not of advection error.
MAX_MASS_SCALE = 1.1
# Multigrid preconditioner: levels stop at this many cells (solved exactly there), Jacobi damping
# (2/3, the usual smoother weight for the 7-point Laplacian) and sweeps before / after the
# coarse correction.
MULTIGRID_COARSEST_CELLS = 512
MULTIGRID_DAMPING = 2.0 / 3.0
MULTIGRID_SMOOTHING = 2
# A step is never split into more substeps than this; beyond it :func:`step` warns and the CFL
# number of each substep stays above ``max_cfl``.
MAX_SUBSTEPS = 64

FACE_OFFSETS = ((0.0, 0.5, 0.5), (0.5, 0.0, 0.5), (0.5, 0.5, 0.0))  # position of index (0,0,0) of u, v, w
CENTRE_OFFSET = (0.5, 0.5, 0.5)
BOUNDARIES = ("open", "closed")
PRECONDITIONERS = ("multigrid", "jacobi")
LIMITERS = ("revert", "clamp")
ADVECTIONS = ("maccormack", "semi_lagrangian")


@dataclass(frozen=True)
class SolverConfig:
    """Scheme settings.

    boundary: "open" or "closed" (all six sides). advection, velocity_advection: "maccormack" or
        "semi_lagrangian", for the density and for the velocity (PhiFlow's smoke demos pair MacCormack
        density with semi-Lagrangian velocity).
    limiter: "revert" (semi-Lagrangian fallback) or "clamp", for MacCormack.
    cg_rel_tol, cg_abs_tol: the projection's stopping rule on the residual's L2 norm (cells / s).
    cg_max_iterations: CG gives up (and warns) after this many iterations.
    preconditioner: "multigrid" (a V-cycle, :class:`Multigrid`) or "jacobi" (the diagonal).
    max_cfl: a step whose CFL number ``max|u| dt`` (cells) exceeds this is split into substeps.
    conserve_mass: after each advection, scale the density so that its total is the total before
        minus what the face velocities carried out through open sides (:func:`conserve_mass`).
    """

    boundary: str = "open"
    advection: str = "maccormack"
    velocity_advection: str = "maccormack"
    limiter: str = "revert"
    cg_rel_tol: float = 1e-5
    cg_abs_tol: float = 1e-7
    cg_max_iterations: int = 1000
    preconditioner: str = "multigrid"
    max_cfl: float = 1.0
    conserve_mass: bool = True

    def __post_init__(self):
        for name, value, allowed in (("boundary", self.boundary, BOUNDARIES), ("limiter", self.limiter, LIMITERS),
                                     ("advection", self.advection, ADVECTIONS),
                                     ("velocity_advection", self.velocity_advection, ADVECTIONS),
                                     ("preconditioner", self.preconditioner, PRECONDITIONERS)):
            if value not in allowed:
                raise ValueError(f"SolverConfig.{name} is {value!r}; expected one of {list(allowed)}")
        checks = {"cg_rel_tol": self.cg_rel_tol > 0, "cg_abs_tol": self.cg_abs_tol >= 0,
                  "cg_max_iterations": self.cg_max_iterations >= 1, "max_cfl": self.max_cfl > 0}
        for name, ok in checks.items():
            if not ok:
                raise ValueError(f"SolverConfig.{name} = {getattr(self, name)} is out of range")


@dataclass(frozen=True)
class Sphere:
    """A sphere in cell coordinates: ``centre (3,)`` (cells from the grid corner), ``radius`` (cells)."""

    centre: tuple[float, float, float]
    radius: float


@dataclass(frozen=True)
class Effects:
    """What a scenario simulates; ``None`` leaves the effect (and its pass) out.

    buoyancy: upward acceleration (cells / s^2) of smoke at ``reference_density``.
    reference_density: density at which the buoyancy is ``buoyancy`` (the initial peak, usually).
    wind: a constant acceleration (cells / s^2) on every face. local_wind: the same inside ``local_wind_region``.
    obstacle: a solid sphere.
    """

    buoyancy: float | None = None
    reference_density: float = 1.0
    wind: tuple[float, float, float] | None = None
    local_wind: tuple[float, float, float] | None = None
    local_wind_region: Sphere | None = None
    obstacle: Sphere | None = None

    def __post_init__(self):
        if (self.local_wind is None) != (self.local_wind_region is None):
            raise ValueError("Effects.local_wind and Effects.local_wind_region go together")
        for name in ("wind", "local_wind"):
            value = getattr(self, name)
            if value is not None and (len(value) != 3 or not all(math.isfinite(c) for c in value)):
                raise ValueError(f"Effects.{name} = {value} is not 3 finite numbers")
        for name in ("local_wind_region", "obstacle"):
            sphere = getattr(self, name)
            if sphere is not None and not (sphere.radius > 0 and len(sphere.centre) == 3):
                raise ValueError(f"Effects.{name} = {sphere} needs a centre of 3 numbers and a positive radius")


@dataclass(frozen=True)
class Setup:
    """Everything a step needs besides the state: the scheme, the effects and the solid mask."""

    config: SolverConfig
    effects: Effects
    solid: torch.Tensor | None  # (X, Y, Z) uint8, 1 inside the obstacle; None without one
    projection: "Projection"  # the pressure operator and preconditioner of this grid and solid


@dataclass(frozen=True)
class StepStats:
    """What the last step did: ``operators`` in the order they ran, CG work, substeps, CFL."""

    operators: tuple[str, ...] = ()
    cg_iterations: int = 0
    cg_residual: float = 0.0  # |r|_2 of the last projection (the last substep's)
    cg_converged: bool = True
    substeps: int = 1
    cfl: float = 0.0


@dataclass(frozen=True)
class SmokeState:
    """Density (X,Y,Z), face velocities u (X+1,Y,Z), v (X,Y+1,Z), w (X,Y,Z+1) in cells / s,
    pressure (X,Y,Z) (the warm start of the next projection), and the last step's stats."""

    density: torch.Tensor
    u: torch.Tensor
    v: torch.Tensor
    w: torch.Tensor
    pressure: torch.Tensor
    stats: StepStats = field(default_factory=StepStats)

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(self.density.shape)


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
def _velocity_kernel(u: ti.types.ndarray(dtype=ti.f32, ndim=3), v: ti.types.ndarray(dtype=ti.f32, ndim=3),
                     w: ti.types.ndarray(dtype=ti.f32, ndim=3), vel: ti.types.ndarray(dtype=ti.f32, ndim=4),
                     ox: ti.f32, oy: ti.f32, oz: ti.f32, ghost_vel: ti.i32):
    """vel[I] = the velocity at the position of index I of a field with offset o (sampled once, used thrice)."""
    offset = ti.math.vec3(ox, oy, oz)
    for i, j, k in ti.ndrange(vel.shape[0], vel.shape[1], vel.shape[2]):
        value = _velocity(u, v, w, ti.math.vec3(i, j, k) + offset, ghost_vel)
        for c in ti.static(range(3)):
            vel[i, j, k, c] = value[c]


@ti.kernel
def _trace_kernel(src: ti.types.ndarray(dtype=ti.f32, ndim=3), vel: ti.types.ndarray(dtype=ti.f32, ndim=4),
                  out: ti.types.ndarray(dtype=ti.f32, ndim=3), signed_dt: ti.f32, ghost_src: ti.i32):
    """out[I] = src at ``I + signed_dt * vel[I]`` (in the field's own index space)."""
    for i, j, k in out:
        p = ti.math.vec3(i, j, k) + signed_dt * ti.math.vec3(vel[i, j, k, 0], vel[i, j, k, 1], vel[i, j, k, 2])
        out[i, j, k] = _sample(src, p, ghost_src)


@ti.kernel
def _maccormack_kernel(q: ti.types.ndarray(dtype=ti.f32, ndim=3), forward: ti.types.ndarray(dtype=ti.f32, ndim=3),
                       back: ti.types.ndarray(dtype=ti.f32, ndim=3), vel: ti.types.ndarray(dtype=ti.f32, ndim=4),
                       out: ti.types.ndarray(dtype=ti.f32, ndim=3), dt: ti.f32, ghost_q: ti.i32, clamp: ti.i32):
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


def _advect_field(q: torch.Tensor, u, v, w, dt: float, offset, ghost_q: int, ghost_vel: int, advection: str,
                  config: SolverConfig) -> torch.Tensor:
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
    density = _advect_field(state.density, u, v, w, dt, CENTRE_OFFSET, ghost_density, ghost_velocity, config.advection,
                            config)
    faces = [_advect_field(q, u, v, w, dt, FACE_OFFSETS[a], ghost_velocity, ghost_velocity, config.velocity_advection,
                           config)
             for a, q in enumerate((u, v, w))]
    return replace(state, density=density, u=faces[0], v=faces[1], w=faces[2])


def close_walls(state: SmokeState) -> SmokeState:
    """Zero normal velocity on the six boundary faces (closed walls), after advection and forces."""
    u, v, w = state.u.clone(), state.v.clone(), state.w.clone()
    _closed_walls_kernel(u, v, w)
    return replace(state, u=u, v=v, w=w)


@ti.kernel
def _closed_walls_kernel(u: ti.types.ndarray(dtype=ti.f32, ndim=3), v: ti.types.ndarray(dtype=ti.f32, ndim=3),
                         w: ti.types.ndarray(dtype=ti.f32, ndim=3)):
    for i, j, k in u:
        if i == 0 or i == u.shape[0] - 1:
            u[i, j, k] = 0.0
    for i, j, k in v:
        if j == 0 or j == v.shape[1] - 1:
            v[i, j, k] = 0.0
    for i, j, k in w:
        if k == 0 or k == w.shape[2] - 1:
            w[i, j, k] = 0.0


# ---------------------------------------------------------------------------------------------
# Forces and obstacle
# ---------------------------------------------------------------------------------------------
@ti.kernel
def _buoyancy_kernel(v: ti.types.ndarray(dtype=ti.f32, ndim=3), density: ti.types.ndarray(dtype=ti.f32, ndim=3),
                     scale: ti.f32):
    """v += scale * rho at each v face (rho: mean of the cells below and above, one at a wall)."""
    ny = density.shape[1]
    for i, j, k in v:
        below = density[i, ti.max(j - 1, 0), k]
        above = density[i, ti.min(j, ny - 1), k]
        v[i, j, k] += scale * 0.5 * (below + above)


@ti.kernel
def _force_kernel(q: ti.types.ndarray(dtype=ti.f32, ndim=3), ox: ti.f32, oy: ti.f32, oz: ti.f32, increment: ti.f32,
                  cx: ti.f32, cy: ti.f32, cz: ti.f32, radius: ti.f32, local: ti.i32):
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
def _obstacle_kernel(solid: ti.types.ndarray(dtype=ti.u8, ndim=3), density: ti.types.ndarray(dtype=ti.f32, ndim=3),
                     u: ti.types.ndarray(dtype=ti.f32, ndim=3), v: ti.types.ndarray(dtype=ti.f32, ndim=3),
                     w: ti.types.ndarray(dtype=ti.f32, ndim=3)):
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
    solid = torch.zeros(shape, dtype=torch.uint8, device=_device())
    _sphere_mask_kernel(solid, *sphere.centre, sphere.radius)
    return solid


def apply_obstacle(state: SmokeState, solid: torch.Tensor) -> SmokeState:
    density, u, v, w = state.density.clone(), state.u.clone(), state.v.clone(), state.w.clone()
    _obstacle_kernel(solid, density, u, v, w)
    return replace(state, density=density, u=u, v=v, w=w)


# ---------------------------------------------------------------------------------------------
# Pressure projection (torch: stencils and reductions, where it beats taichi's ndarray loops)
# ---------------------------------------------------------------------------------------------
def _pad(q: torch.Tensor, value: float) -> torch.Tensor:
    """q (..., X, Y, Z) with ``value`` around its last three axes: (..., X+2, Y+2, Z+2)."""
    return torch.nn.functional.pad(q, (1, 1, 1, 1, 1, 1), value=value)


def _neighbour_sum(padded: torch.Tensor) -> torch.Tensor:
    """Sum of the six axis neighbours of each interior cell of a padded (..., X+2, Y+2, Z+2) array."""
    c = slice(1, -1)
    return (padded[..., 2:, c, c] + padded[..., :-2, c, c] + padded[..., c, 2:, c] + padded[..., c, :-2, c]
            + padded[..., c, c, 2:] + padded[..., c, c, :-2])


@dataclass(frozen=True)
class PressureOperator:
    """A = -L / h^2 on the fluid cells: ``(A p)_c = (diag_c p_c - sum_n p_n) / h^2`` over fluid neighbours n.

    ``diag`` counts a cell's fluid neighbours plus its open-side ghosts (Dirichlet p = 0 one cell
    outside); walls and solid cells add nothing (Neumann). ``fluid`` (X,Y,Z) is 1 in fluid cells;
    ``spacing`` h is 1 on the simulation grid and doubles on each multigrid level.
    """

    fluid: torch.Tensor
    diag: torch.Tensor
    inverse_diag: torch.Tensor  # Jacobi: h^2 / diag, 0 where diag is 0
    open_sides: bool
    fluid_cells: float
    spacing: float = 1.0

    @staticmethod
    def build(fluid: torch.Tensor, open_sides: bool, spacing: float = 1.0) -> "PressureOperator":
        diag = fluid * _neighbour_sum(_pad(fluid, 1.0 if open_sides else 0.0))
        inverse_diag = torch.where(diag > 0, spacing**2 / diag.clamp(min=1.0), torch.zeros_like(diag))  # diag: 0 or >= 1
        return PressureOperator(fluid, diag, inverse_diag, open_sides, max(float(fluid.sum()), 1.0), spacing)

    def apply(self, p: torch.Tensor) -> torch.Tensor:
        """A p for p (..., X, Y, Z) that is zero outside the fluid cells."""
        return self.fluid * (self.diag * p - _neighbour_sum(_pad(p, 0.0))) / self.spacing**2

    def remove_mean(self, r: torch.Tensor) -> torch.Tensor:
        """r minus its mean over the fluid cells (closed box: A's null space is the constants)."""
        return r if self.open_sides else r - self.fluid * (float((r * self.fluid).sum()) / self.fluid_cells)


def _even(q: torch.Tensor) -> torch.Tensor:
    """q (X,Y,Z) zero-padded at the far end of each odd axis."""
    return torch.nn.functional.pad(q, (0, q.shape[2] % 2, 0, q.shape[1] % 2, 0, q.shape[0] % 2))


def restrict(r: torch.Tensor) -> torch.Tensor:
    """The mean of each 2x2x2 block (odd axes padded with zeros): (ceil(X/2), ceil(Y/2), ceil(Z/2))."""
    return torch.nn.functional.avg_pool3d(_even(r)[None, None], 2)[0, 0]


def prolong(e: torch.Tensor, shape: tuple[int, int, int]) -> torch.Tensor:
    """Each coarse value copied to its 2x2x2 children, cropped to ``shape``."""
    fine = e.repeat_interleave(2, 0).repeat_interleave(2, 1).repeat_interleave(2, 2)
    return fine[: shape[0], : shape[1], : shape[2]]


@dataclass(frozen=True)
class Multigrid:
    """A symmetric V-cycle, the preconditioner of CG (after McAdams et al. 2010), in torch.

    Levels halve the grid (a coarse cell is fluid when any of its children is), each with the
    operator re-discretised at its spacing; restriction averages 2x2x2 blocks and prolongation
    copies (so restriction = prolongation^T / 8, which keeps the cycle symmetric); damped Jacobi
    smooths ``smoothing`` times before and after the coarse correction; the coarsest level (at
    most ``MULTIGRID_COARSEST_CELLS`` cells) is solved exactly with a pseudo-inverse (its null
    space, the constants of a closed box, removed).
    """

    levels: tuple[PressureOperator, ...]
    coarsest_inverse: torch.Tensor  # (N, N) pseudo-inverse of the coarsest operator

    @staticmethod
    def build(top: PressureOperator) -> "Multigrid | None":
        """The hierarchy below ``top``; None when it cannot reach a small enough coarsest level."""
        levels = [top]
        while levels[-1].fluid.numel() > MULTIGRID_COARSEST_CELLS and min(levels[-1].fluid.shape) > 1:
            fine = levels[-1]
            coarse_fluid = torch.nn.functional.max_pool3d(_even(fine.fluid)[None, None], 2)[0, 0]
            levels.append(PressureOperator.build(coarse_fluid, fine.open_sides, fine.spacing * 2.0))
        bottom = levels[-1]
        cells = bottom.fluid.numel()
        if cells > MULTIGRID_COARSEST_CELLS:  # a thin grid (an axis of 1) cannot coarsen that far
            return None
        fluid = bottom.fluid.double()
        basis = fluid * torch.eye(cells, dtype=torch.float64, device=fluid.device).reshape(cells, *fluid.shape)
        matrix = (fluid * (bottom.diag.double() * basis - _neighbour_sum(_pad(basis, 0.0)))
                  / bottom.spacing**2).reshape(cells, cells)  # F (D - N) F: solid cells decoupled
        inverse = torch.linalg.pinv(matrix, hermitian=True).float()
        return Multigrid(tuple(levels), inverse)

    def apply(self, r: torch.Tensor, level: int = 0) -> torch.Tensor:
        """z = M^-1 r, an approximate solve of A z = r."""
        op = self.levels[level]
        if level == len(self.levels) - 1:
            return op.fluid * (self.coarsest_inverse @ r.reshape(-1)).reshape(r.shape)
        z = MULTIGRID_DAMPING * op.inverse_diag * r
        for _ in range(MULTIGRID_SMOOTHING - 1):
            z = z + MULTIGRID_DAMPING * op.inverse_diag * (r - op.apply(z))
        coarse = self.apply(restrict(r - op.apply(z)), level + 1)
        z = z + op.fluid * prolong(coarse, tuple(r.shape))
        for _ in range(MULTIGRID_SMOOTHING):
            z = z + MULTIGRID_DAMPING * op.inverse_diag * (r - op.apply(z))
        return z


@dataclass(frozen=True)
class Projection:
    """What a projection needs besides the state: the operator and the preconditioner's data."""

    operator: PressureOperator
    multigrid: Multigrid | None  # None: Jacobi (asked for, or a grid too thin to coarsen)

    @staticmethod
    def build(shape: tuple[int, int, int], solid: torch.Tensor | None, config: "SolverConfig", device) -> "Projection":
        fluid = torch.ones(shape, dtype=torch.float32, device=device) if solid is None else (1.0 - solid.float())
        operator = PressureOperator.build(fluid, config.boundary == "open")
        return Projection(operator, Multigrid.build(operator) if config.preconditioner == "multigrid" else None)

    def precondition(self, r: torch.Tensor) -> torch.Tensor:
        if self.multigrid is None:
            return self.operator.inverse_diag * r
        return self.operator.remove_mean(self.multigrid.apply(r))


def divergence(u: torch.Tensor, v: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """(X, Y, Z) net outflow of each cell, cells / s."""
    return (u[1:] - u[:-1]) + (v[:, 1:] - v[:, :-1]) + (w[:, :, 1:] - w[:, :, :-1])


def project(state: SmokeState, config: SolverConfig, solid: torch.Tensor | None = None,
            projection: Projection | None = None) -> SmokeState:
    """Make the face velocities divergence-free; CG warm-started from ``state.pressure``.

    ``projection``: the operator and preconditioner for this grid and solid; built here from
    ``solid`` when None (``solid`` is not read otherwise).
    """
    if projection is None:
        projection = Projection.build(state.shape, solid, config, state.density.device)
    operator = projection.operator
    rhs = operator.remove_mean(-operator.fluid * divergence(state.u, state.v, state.w))
    pressure, iterations, residual, converged = _conjugate_gradient(projection, rhs, state.pressure * operator.fluid,
                                                                    config)
    node = _pad(operator.fluid, 1.0 if operator.open_sides else 0.0)  # pressure nodes: fluid cells and open ghosts
    p = _pad(pressure, 0.0)
    c = slice(1, -1)
    u = state.u - node[1:, c, c] * node[:-1, c, c] * (p[1:, c, c] - p[:-1, c, c])
    v = state.v - node[c, 1:, c] * node[c, :-1, c] * (p[c, 1:, c] - p[c, :-1, c])
    w = state.w - node[c, c, 1:] * node[c, c, :-1] * (p[c, c, 1:] - p[c, c, :-1])
    stats = replace(state.stats, cg_iterations=state.stats.cg_iterations + iterations, cg_residual=residual,
                    cg_converged=state.stats.cg_converged and converged)
    return replace(state, u=u, v=v, w=w, pressure=pressure, stats=stats)


def _conjugate_gradient(projection: Projection, rhs: torch.Tensor, x: torch.Tensor,
                        config: SolverConfig) -> tuple[torch.Tensor, int, float, bool]:
    """Preconditioned CG on A x = rhs from x; returns x, iterations, |r|_2, converged.

    Closed box: float32 rounding leaves the residual a small constant part that CG cannot remove
    and that would make x drift and the iteration diverge, so it is taken out after every update.
    """
    rhs_norm = float(torch.linalg.vector_norm(rhs))
    if rhs_norm <= RHS_FLOOR:
        return torch.zeros_like(x), 0, 0.0, True
    tolerance = max(config.cg_rel_tol * rhs_norm, config.cg_abs_tol, CG_PRECISION_FLOOR * rhs_norm)
    operator = projection.operator
    r = operator.remove_mean(rhs - operator.apply(x))
    z = projection.precondition(r)
    d = z.clone()
    rz = float((r * z).sum())
    residual = float(torch.linalg.vector_norm(r))
    iterations = 0
    while residual > tolerance and iterations < config.cg_max_iterations:
        ad = operator.apply(d)
        curvature = float((d * ad).sum())
        if not (curvature > 0 and math.isfinite(curvature)):  # A is positive definite on what is left; 0 means r = 0
            break
        alpha = rz / curvature
        x = x + alpha * d
        r = operator.remove_mean(r - alpha * ad)
        residual = float(torch.linalg.vector_norm(r))
        iterations += 1
        z = projection.precondition(r)
        rz_new = float((r * z).sum())
        if not rz > CG_CURVATURE_FLOOR:  # r = 0 in M's norm: converged to rounding
            break
        d = z + (rz_new / rz) * d
        rz = rz_new
    converged = residual <= tolerance
    if not converged:
        warnings.warn(f"pressure CG stopped after {iterations} iterations at residual {residual:.3g} "
                      f"(target {tolerance:.3g}); raise simulate.solver.cg_max_iterations or loosen cg_rel_tol",
                      RuntimeWarning, stacklevel=3)
    return x, iterations, residual, converged


# ---------------------------------------------------------------------------------------------
# Step and driver
# ---------------------------------------------------------------------------------------------
def _device() -> torch.device:
    return torch.device("cuda" if taichi_runtime.init() == "cuda" else "cpu")


def cfl_number(state: SmokeState, dt: float) -> float:
    """max |face velocity| * dt, in cells."""
    return dt * max(float(q.abs().max()) if q.numel() else 0.0 for q in (state.u, state.v, state.w))


def boundary_outflow(state: SmokeState, dt: float) -> float:
    """Density that leaves through the six sides in ``dt``: outward face speed x the boundary cell's density x dt."""
    d = state.density
    out = 0.0
    for q, axis in ((state.u, 0), (state.v, 1), (state.w, 2)):
        low, high = q.select(axis, 0), q.select(axis, q.shape[axis] - 1)
        out += float((torch.clamp(-low, min=0.0) * d.select(axis, 0)).sum())
        out += float((torch.clamp(high, min=0.0) * d.select(axis, d.shape[axis] - 1)).sum())
    return out * dt


def conserve_mass(before: SmokeState, after: SmokeState, dt: float, open_sides: bool) -> SmokeState:
    """``after`` with its density scaled to the mass of ``before`` less the boundary outflow (open sides).

    MacCormack and semi-Lagrangian advection are not conservative: on a sparse, noisy asset
    density MacCormack's correction gained 19% of the mass in 20 steps of the toy scene, and
    semi-Lagrangian lost 9%. The scale is kept within ``[1 / MAX_MASS_SCALE, MAX_MASS_SCALE]`` a
    step, and skipped when there is (almost) no smoke left.
    """
    target = float(before.density.double().sum()) - (boundary_outflow(before, dt) if open_sides else 0.0)
    current = float(after.density.double().sum())
    if current <= MASS_FLOOR or target <= 0.0:
        return after
    scale = min(max(target / current, 1.0 / MAX_MASS_SCALE), MAX_MASS_SCALE)
    return replace(after, density=after.density * scale)


def _substep(state: SmokeState, dt: float, setup: Setup) -> tuple[SmokeState, list[str]]:
    operators = ["advect"]
    advected = advect(state, dt, setup.config)
    if setup.config.conserve_mass:
        advected = conserve_mass(state, advected, dt, setup.config.boundary == "open")
        operators.append("conserve_mass")
    state = advected
    state, forces = apply_forces(state, dt, setup.effects)
    operators += forces
    if setup.config.boundary == "closed":
        state = close_walls(state)
        operators.append("close_walls")
    if setup.solid is not None:
        state = apply_obstacle(state, setup.solid)
        operators.append("obstacle")
    state = project(state, setup.config, setup.solid, setup.projection)
    operators.append("project")
    return state, operators


def step(state: SmokeState, dt: float, setup: Setup) -> SmokeState:
    """Advance ``dt`` seconds; substeps keep each one's CFL number at most ``max_cfl``."""
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"step: dt = {dt} must be a positive number of seconds")
    cfl = cfl_number(state, dt)
    if not math.isfinite(cfl):
        raise FloatingPointError(f"step: the velocity holds NaN or Inf (CFL {cfl})")
    substeps = max(1, math.ceil(cfl / setup.config.max_cfl))
    if substeps > MAX_SUBSTEPS:
        warnings.warn(f"CFL {cfl:.3g} needs {substeps} substeps of max_cfl {setup.config.max_cfl}; taking "
                      f"{MAX_SUBSTEPS} (CFL {cfl / MAX_SUBSTEPS:.3g} each): lower dt or the wind",
                      RuntimeWarning, stacklevel=2)
        substeps = MAX_SUBSTEPS
    state = replace(state, stats=StepStats())
    operators: list[str] = []
    for _ in range(substeps):
        state, ran = _substep(state, dt / substeps, setup)
        operators += ran
    return replace(state, stats=replace(state.stats, operators=tuple(operators), substeps=substeps, cfl=cfl))


def make_setup(shape: tuple[int, int, int], effects: Effects, config: SolverConfig) -> Setup:
    """The solid mask of the effects' obstacle (if any) and the rest, ready for :func:`step`."""
    solid = sphere_mask(shape, effects.obstacle) if effects.obstacle is not None else None
    return Setup(config=config, effects=effects, solid=solid,
                 projection=Projection.build(shape, solid, config, _device()))


def faces_from_centres(velocity: np.ndarray, boundary: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cell-centred (X,Y,Z,3) velocity -> face arrays u, v, w by averaging the two cells of a face;
    boundary faces take their one cell's value (open) or zero (closed)."""
    faces = []
    for axis in range(3):
        comp = np.moveaxis(velocity[..., axis].astype(np.float32), axis, 0)
        inner = 0.5 * (comp[1:] + comp[:-1])
        edge = (comp[:1], comp[-1:]) if boundary == "open" else (np.zeros_like(comp[:1]), np.zeros_like(comp[-1:]))
        faces.append(np.moveaxis(np.concatenate([edge[0], inner, edge[1]]), 0, axis))
    return tuple(faces)


def centres_from_faces(state: SmokeState) -> np.ndarray:
    """(X,Y,Z,3) cell-centred velocity, the mean of each cell's two faces per axis (cells / s)."""
    u, v, w = (q.detach().cpu().numpy() for q in (state.u, state.v, state.w))
    return np.stack([0.5 * (u[1:] + u[:-1]), 0.5 * (v[:, 1:] + v[:, :-1]), 0.5 * (w[:, :, 1:] + w[:, :, :-1])], axis=-1)


def initial_state(density: np.ndarray, velocity: np.ndarray, setup: Setup) -> SmokeState:
    """State from a density (X,Y,Z) and a cell-centred velocity (X,Y,Z,3) in cells / s, made
    divergence-free (and obstacle-free) before the first step."""
    if density.ndim != 3 or velocity.shape != density.shape + (3,):
        raise ValueError(f"initial_state: density {density.shape} and velocity {velocity.shape} must be "
                         "(X, Y, Z) and (X, Y, Z, 3)")
    if not (np.isfinite(density).all() and np.isfinite(velocity).all()):
        raise ValueError("initial_state: density or velocity holds NaN or Inf")
    device = _device()
    u, v, w = (torch.as_tensor(np.ascontiguousarray(q), device=device) for q in faces_from_centres(velocity, setup.config.boundary))
    state = SmokeState(density=torch.as_tensor(np.ascontiguousarray(density, dtype=np.float32), device=device),
                       u=u, v=v, w=w, pressure=torch.zeros(density.shape, dtype=torch.float32, device=device))
    if setup.solid is not None:
        state = apply_obstacle(state, setup.solid)
    return project(state, setup.config, setup.solid, setup.projection)


def simulate(state: SmokeState, setup: Setup, steps: int, dt: float, progress=None):
    """Run ``steps`` steps; returns density (steps+1, X,Y,Z), cell-centred velocity (steps+1, X,Y,Z,3)
    (index 0 the initial state) and the per-step stats. ``progress``: optional tqdm-like ``update()``."""
    densities = [state.density.cpu().numpy().copy()]
    velocities = [centres_from_faces(state)]
    stats = []
    for _ in range(steps):
        state = step(state, dt, setup)
        densities.append(state.density.cpu().numpy().copy())
        velocities.append(centres_from_faces(state))
        stats.append(state.stats)
        if progress is not None:
            progress.update()
    return np.stack(densities), np.stack(velocities), stats
