"""Position-based fluids for the physical particles (after FluidNexus). Pure numerics.

The physical particles are a gas simulated by position-based fluids (Macklin & Mueller 2013) in
the variant of FluidNexus (``FluidDynamics/gaussian_splatting/gm_fluid.py`` of ueoo/FluidNexus,
methods ``guess_hidden_particles``, ``project_gas_constraints``, ``confirm_guess_hidden_particles``,
``update_visual_particles``; constants from ``FluidDynamics/arguments/__init__.py`` and
``configs/fluid_nexus_smoke_dynamics.json``). One :func:`step` of length ``dt``:

1. forces: ``v* = v + dt * (0, buoyancy, 0)``; FluidNexus writes the buoyancy as ``alpha * g``
   with ``g = (0, -9.8, 0)`` and ``alpha < 0`` for a gas, so ``buoyancy = -alpha * gravity`` is an
   upward acceleration in PBF units / s^2. There is no separate gravity: the net vertical force of
   a smoke particle is its buoyancy.
2. predict ``x* = x + dt v*``; neighbour lists at ``x*`` (radius ``kernel_radius``, the particle
   itself first, at most ``max_neighbours``), kept for the whole step.
3. ``solver_iterations`` Jacobi iterations of the density constraint ``C_i = rho_i / rho0 - 1``,
   ``rho_i = sum_j W_poly6(x_i - x_j)`` (unit masses, the particle itself included):
   ``lambda_i = -C_i / (|sum_j grad W_ij / rho0|^2 + sum_j |grad W_ij / rho0|^2 + relaxation)``
   (``relaxation`` is PBF's constraint-force-mixing epsilon, 0.01), and
   ``dx_i = (1/rho0) sum_j (lambda_i + lambda_j + s_corr_ij) grad W_spiky(x_i - x_j)`` with the
   artificial pressure ``s_corr = -scorr_k (W(x_i - x_j) / W(scorr_dq * h))^scorr_n``. FluidNexus
   divides ``dx_i`` by the particle's neighbour count (itself included): Flex-style constraint
   averaging, ``constraint_averaging=True``; ``False`` gives textbook PBF.
4. the gas drag of Macklin et al. 2014 ("Unified particle physics", Sec. 7.1), FluidNexus's
   ``k = 3``: in every solver iteration each particle gains the force
   ``f_i += -gas_drag * v*_i * (1 - rho_i / rho0)``; it damps particles at the sparse free surface
   (``rho < rho0``), standing in for the surrounding air, and speeds up compressed ones
   (``rho > rho0``: with the defaults ``v`` grows by up to ``0.99 (rho / rho0 - 1)`` per step, an
   explicit term that can overshoot when a cloud starts well above rest). FluidNexus stores this force and adds
   ``dt * f`` to the velocity at the start of the next step; :func:`step` is stateless, so it adds
   it to the returned velocity instead (the positions of a run are the same either way).
5. ``v_new = (x_new - x) / dt + dt * f``.

The domain is unbounded (FluidNexus removes particles with too few neighbours and adds emitted
ones outside the solver; that bookkeeping belongs to the caller). FluidNexus recomputes its
neighbour graph in every solver iteration; here it is built once per step at the predicted
positions, as in Macklin & Mueller: a pair that comes within ``h`` only during the iterations
is not seen until the next step.

Units: PBF units, ``x_pbf = scale * x_world``. FluidNexus uses ``scale = 100`` for its capture rig;
our worlds (camera at distance ~1) and particle counts (~500-2000) differ, so :func:`world_scale`
picks the scale at which the initial particles have the rest density on average.

Fast paths are taichi kernels (``ti.types.ndarray`` arguments only, started through
:func:`wildsmoke.core.taichi_runtime.init`; call that first to choose the thread count);
:func:`step_reference` is the plain numpy version the tests compare against. Neighbour search is a
cell grid of side ``radius``: particles sorted by cell key, each query binary-searches its 27
neighbour cells (no hashing, so no duplicate candidates).
"""

import math
from dataclasses import dataclass

import numpy as np
import torch

from wildsmoke.core import taichi_runtime
from wildsmoke.core.taichi_runtime import ti
from wildsmoke.particles.pbf.neighbours import Grid, check_points, interpolate_kernel, neighbours, poly6, row, to_taichi
from wildsmoke.settings import check_settings, setting

# ---------------------------------------------------------------------------------------------
# Numerical guards (each used at the line it protects).
# ---------------------------------------------------------------------------------------------
# Pairs closer than this (PBF units; 1e-8 world units at scale 100) have no defined direction: the
# spiky gradient is taken as zero there (its limit along any direction is finite but direction-
# dependent). Coincident particles therefore exert no density correction on each other; they do
# count in each other's density.
COINCIDENT_DISTANCE = 1e-6

# The buoyancy fraction is kept this far from 0 and 1 before the logit in
# :func:`buoyancy_to_unconstrained` (the logit of 0 or 1 is infinite).
BUOYANCY_FRACTION_EPS = 1e-6

# FluidNexus's |g| (PBF units / s^2) and the magnitude of its default gas buoyancy factor alpha
# (-1.5 in its arguments; -1.0 while stabilising the first frame; 0.0 with an initial velocity in
# its smoke-dynamics config). The buoyancy range below is alpha in [-1.5, 0].
FLUIDNEXUS_GRAVITY = 9.8

FLUIDNEXUS_MAX_ALPHA = 1.5


@dataclass(frozen=True)
class PBFConfig:
    """Position-based-fluids settings, FluidNexus's values; lengths in PBF units (world x scale)."""

    kernel_radius: float = setting(
        2.0, "h of the poly6 / spiky kernels and of the neighbour search (FluidNexus H)", exclusive_minimum=0.0
    )
    rest_density: float = setting(1.5, "rho0 for unit particle masses (FluidNexus p0)", exclusive_minimum=0.0)
    relaxation: float = setting(0.01, "constraint-force mixing epsilon added to the lambda denominator", exclusive_minimum=0.0)
    solver_iterations: int = setting(10, "density-constraint iterations per step", minimum=0)
    dt: float = setting(0.033, "time per step (one video frame at 30 fps)", unit="s", exclusive_minimum=0.0)
    max_neighbours: int = setting(100, "neighbour-list length, the particle itself included (FluidNexus KNN_K)", minimum=1)
    scorr_k: float = setting(0.2, "artificial pressure -k (W(r) / W(dq h))^n: k", minimum=0.0)
    scorr_n: int = setting(4, "artificial pressure: the exponent n", minimum=1)
    scorr_dq: float = setting(0.25, "artificial pressure: dq, a fraction of h", exclusive_minimum=0.0, exclusive_maximum=1.0)
    gas_drag: float = setting(3.0, "drag -k v (1 - rho/rho0) added per solver iteration (FluidNexus k)", unit="1/s", minimum=0.0)
    constraint_averaging: bool = setting(
        True, "divide each position correction by the neighbour count (FluidNexus); false: textbook PBF"
    )
    unilateral: bool = setting(False, "enforce only rho <= rho0 (free-surface PBF); FluidNexus's gas constraint is bilateral")
    gravity: float = setting(
        FLUIDNEXUS_GRAVITY,
        "|g|, only the unit of FluidNexus's alpha: buoyancy = -alpha g (no gravity acts on the gas)",
        unit="PBF units/s^2",
        minimum=0.0,
    )
    buoyancy_min: float = setting(0.0, "lowest learnable buoyancy, an upward acceleration", unit="PBF units/s^2", minimum=0.0)
    buoyancy_max: float = setting(
        FLUIDNEXUS_MAX_ALPHA * FLUIDNEXUS_GRAVITY,
        "highest learnable buoyancy (1.5 g: FluidNexus's alpha down to -1.5)",
        unit="PBF units/s^2",
        minimum=0.0,
    )

    def __post_init__(self):
        check_settings(self)
        if self.buoyancy_max <= self.buoyancy_min:
            raise ValueError(f"PBFConfig: buoyancy_max = {self.buoyancy_max} must exceed buoyancy_min = {self.buoyancy_min}")


# ---------------------------------------------------------------------------------------------
# Kernels (Mueller et al. 2003): poly6 for density, spiky gradient for corrections.
# ---------------------------------------------------------------------------------------------
def poly6_coefficient(h: float) -> float:
    """``315 / (64 pi h^9)``: ``W(r) = c (h^2 - r^2)^3`` for ``r < h``, integrates to 1."""
    return 315.0 / (64.0 * math.pi * h**9)


def poly6_peak(h: float) -> float:
    """``W(0) = 315 / (64 pi h^3)``: one particle's own weight, the least density a particle has."""
    return poly6_coefficient(h) * h**6


def spiky_coefficient(h: float) -> float:
    """``45 / (pi h^6)``: ``grad W(r) = -c (h - |r|)^2 r / |r|`` for ``0 < |r| < h``."""
    return 45.0 / (math.pi * h**6)


def _poly6_np(r2: np.ndarray, h: float) -> np.ndarray:
    return np.where(r2 < h * h, poly6_coefficient(h) * np.clip(h * h - r2, 0.0, None) ** 3, 0.0)


def _spiky_grad_np(d: np.ndarray, r2: np.ndarray, h: float) -> np.ndarray:
    """d (..., 3), r2 (...) -> (..., 3); zero at coincident points and beyond h."""
    r = np.sqrt(r2)
    ok = (r > COINCIDENT_DISTANCE) & (r < h)
    scale = np.where(ok, -spiky_coefficient(h) * (h - r) ** 2 / np.where(ok, r, 1.0), 0.0)  # r > 0 where used
    return scale[..., None] * d


@ti.func
def _spiky_grad(d, r2, h, c):
    g = ti.math.vec3(0.0, 0.0, 0.0)
    r = ti.sqrt(r2)
    if r > COINCIDENT_DISTANCE and r < h:  # no direction for coincident particles
        g = (-c * (h - r) ** 2 / r) * d
    return g


# ---------------------------------------------------------------------------------------------
# PBF step (taichi)
# ---------------------------------------------------------------------------------------------
@ti.kernel
def _predict_kernel(
    x: ti.types.ndarray(dtype=ti.f32, ndim=2),
    v: ti.types.ndarray(dtype=ti.f32, ndim=2),
    buoyancy: ti.f32,
    dt: ti.f32,
    x_pred: ti.types.ndarray(dtype=ti.f32, ndim=2),
    v_pred: ti.types.ndarray(dtype=ti.f32, ndim=2),
    force: ti.types.ndarray(dtype=ti.f32, ndim=2),
):
    for i in range(x.shape[0]):
        for a in ti.static(range(3)):
            va = v[i, a]
            if a == 1:
                va += dt * buoyancy
            v_pred[i, a] = va
            x_pred[i, a] = x[i, a] + dt * va
            force[i, a] = 0.0


@ti.kernel
def _lambda_kernel(
    x: ti.types.ndarray(dtype=ti.f32, ndim=2),
    nbr: ti.types.ndarray(dtype=ti.i32, ndim=2),
    v_pred: ti.types.ndarray(dtype=ti.f32, ndim=2),
    h: ti.f32,
    rho0: ti.f32,
    relaxation: ti.f32,
    c6: ti.f32,
    cs: ti.f32,
    drag: ti.f32,
    unilateral: ti.i32,
    lam: ti.types.ndarray(dtype=ti.f32, ndim=1),
    force: ti.types.ndarray(dtype=ti.f32, ndim=2),
):
    for i in range(x.shape[0]):
        xi = row(x, i)
        rho = 0.0
        grad_i = ti.math.vec3(0.0, 0.0, 0.0)
        sum_sq = 0.0
        for s in range(nbr.shape[1]):
            j = nbr[i, s]
            if j >= 0:
                d = xi - row(x, j)
                r2 = d.dot(d)
                rho += poly6(r2, h, c6)
                if j != i:
                    g = _spiky_grad(d, r2, h, cs) / rho0
                    grad_i += g
                    sum_sq += g.dot(g)
        ratio = rho / rho0
        c = ratio - 1.0
        if unilateral:
            c = ti.max(c, 0.0)
        lam[i] = -c / (grad_i.dot(grad_i) + sum_sq + relaxation)  # relaxation > 0
        for a in ti.static(range(3)):
            force[i, a] += -drag * v_pred[i, a] * (1.0 - ratio)


@ti.kernel
def _delta_kernel(
    x: ti.types.ndarray(dtype=ti.f32, ndim=2),
    nbr: ti.types.ndarray(dtype=ti.i32, ndim=2),
    lam: ti.types.ndarray(dtype=ti.f32, ndim=1),
    h: ti.f32,
    rho0: ti.f32,
    c6: ti.f32,
    cs: ti.f32,
    scorr_k: ti.f32,
    scorr_n: ti.f32,
    w_dq: ti.f32,
    averaging: ti.i32,
    x_out: ti.types.ndarray(dtype=ti.f32, ndim=2),
):
    for i in range(x.shape[0]):
        xi = row(x, i)
        dp = ti.math.vec3(0.0, 0.0, 0.0)
        count = 0
        for s in range(nbr.shape[1]):
            j = nbr[i, s]
            if j >= 0:
                count += 1
                if j != i:
                    d = xi - row(x, j)
                    r2 = d.dot(d)
                    scorr = -scorr_k * ti.pow(poly6(r2, h, c6) / w_dq, scorr_n)  # w_dq > 0 (dq < 1)
                    dp += (lam[i] + lam[j] + scorr) * _spiky_grad(d, r2, h, cs)
        dp /= rho0
        if averaging:
            dp /= ti.cast(ti.max(count, 1), ti.f32)  # count >= 1: the particle itself
        for a in ti.static(range(3)):
            x_out[i, a] = xi[a] + dp[a]


@ti.kernel
def _velocity_kernel(
    x0: ti.types.ndarray(dtype=ti.f32, ndim=2),
    x1: ti.types.ndarray(dtype=ti.f32, ndim=2),
    force: ti.types.ndarray(dtype=ti.f32, ndim=2),
    dt: ti.f32,
    v_out: ti.types.ndarray(dtype=ti.f32, ndim=2),
):
    for i in range(x0.shape[0]):
        for a in ti.static(range(3)):
            v_out[i, a] = (x1[i, a] - x0[i, a]) / dt + dt * force[i, a]  # dt > 0 (config)


def _check_state(positions, velocities):
    x = check_points("positions", positions)
    v = check_points("velocities", velocities)
    if v.shape != x.shape:
        raise ValueError(f"velocities {v.shape} must match positions {x.shape}")
    return x, v


def step(positions: np.ndarray, velocities: np.ndarray, buoyancy: float, config: PBFConfig) -> tuple[np.ndarray, np.ndarray]:
    """One PBF step in taichi (module docstring). positions, velocities (M, 3) float32, PBF units
    and PBF units / s; buoyancy: upward acceleration (PBF units / s^2). Returns the new (M, 3)
    float32 positions and velocities (the latter with the gas drag of this step folded in)."""
    x, v = _check_state(positions, velocities)
    taichi_runtime.init()
    m = x.shape[0]
    if m == 0:
        return x.copy(), v.copy()
    h, rho0 = float(config.kernel_radius), float(config.rest_density)
    c6, cs = poly6_coefficient(h), spiky_coefficient(h)
    w_dq = float(_poly6_np(np.float64((config.scorr_dq * h) ** 2), h))
    x0, v0 = to_taichi(x), to_taichi(v)
    x_pred, v_pred, x_next = (ti.ndarray(dtype=ti.f32, shape=(m, 3)) for _ in range(3))
    force = ti.ndarray(dtype=ti.f32, shape=(m, 3))
    lam = ti.ndarray(dtype=ti.f32, shape=(m,))
    _predict_kernel(x0, v0, float(buoyancy), float(config.dt), x_pred, v_pred, force)
    grid = Grid(x_pred.to_numpy(), h)
    nbr, _ = grid.query(grid.sources, m, h, config.max_neighbours, self_first=True)
    for _ in range(config.solver_iterations):
        _lambda_kernel(
            x_pred,
            nbr,
            v_pred,
            h,
            rho0,
            float(config.relaxation),
            c6,
            cs,
            float(config.gas_drag),
            int(config.unilateral),
            lam,
            force,
        )
        _delta_kernel(
            x_pred,
            nbr,
            lam,
            h,
            rho0,
            c6,
            cs,
            float(config.scorr_k),
            float(config.scorr_n),
            w_dq,
            int(config.constraint_averaging),
            x_next,
        )
        x_pred, x_next = x_next, x_pred
    v_out = ti.ndarray(dtype=ti.f32, shape=(m, 3))
    _velocity_kernel(x0, x_pred, force, float(config.dt), v_out)
    return x_pred.to_numpy(), v_out.to_numpy()


def step_reference(
    positions: np.ndarray, velocities: np.ndarray, buoyancy: float, config: PBFConfig
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`step` in plain numpy (float64 inside, float32 out) with brute-force neighbours.

    O(M^2) memory: for tests. Neighbours are all particles within the radius (no cap), so it agrees
    with :func:`step` when no particle has more than ``max_neighbours`` (itself included).
    """
    x, v = _check_state(positions, velocities)
    x, v = x.astype(np.float64), v.astype(np.float64)
    h, rho0, dt = config.kernel_radius, config.rest_density, config.dt
    w_dq = _poly6_np(np.float64((config.scorr_dq * h) ** 2), h)
    v_pred = v + dt * np.array([0.0, buoyancy, 0.0])
    xp = x + dt * v_pred
    d = xp[:, None, :] - xp[None, :, :]
    within = (d * d).sum(-1) < h * h  # fixed for the step, self included
    others = within & ~np.eye(len(x), dtype=bool)
    count = within.sum(1)
    force = np.zeros_like(x)
    for _ in range(config.solver_iterations):
        d = xp[:, None, :] - xp[None, :, :]
        r2 = (d * d).sum(-1)
        w = _poly6_np(r2, h)
        rho = (w * within).sum(1)
        grad = _spiky_grad_np(d, r2, h) * others[..., None] / rho0  # (M, M, 3): grad_{x_i} W_ij / rho0
        denom = (grad.sum(1) ** 2).sum(1) + (grad**2).sum((1, 2)) + config.relaxation
        ratio = rho / rho0
        c = np.maximum(ratio - 1.0, 0.0) if config.unilateral else ratio - 1.0
        lam = -c / denom
        force += -config.gas_drag * v_pred * (1.0 - ratio)[:, None]
        scorr = -config.scorr_k * (w / w_dq) ** config.scorr_n
        dp = ((lam[:, None] + lam[None, :] + scorr)[..., None] * grad).sum(1)
        if config.constraint_averaging:
            dp /= np.maximum(count, 1)[:, None]  # count >= 1: the particle itself
        xp = xp + dp
    v_new = (xp - x) / dt + dt * force
    return xp.astype(np.float32), v_new.astype(np.float32)


# ---------------------------------------------------------------------------------------------
# Differentiable density (torch) for the physical-particle losses
# ---------------------------------------------------------------------------------------------
def density_torch(positions: torch.Tensor, nbrs, config: PBFConfig) -> torch.Tensor:
    """(M,) poly6 density ``sum_j W(x_i - x_j)`` over the given lists, differentiable in positions.

    positions (M, 3) PBF units; nbrs (M, K) indices, -1 padded (numpy or torch), as from
    :func:`neighbours` (which lists the particle itself, so it counts in its own density). Uses
    squared distances only (no sqrt), so coincident particles have finite gradients (zero).
    """
    if positions.ndim != 2 or positions.shape[1] != 3:
        raise ValueError(f"positions must be (M, 3), got {tuple(positions.shape)}")
    nb = torch.as_tensor(np.asarray(nbrs) if not torch.is_tensor(nbrs) else nbrs, device=positions.device).long()
    if nb.ndim != 2 or nb.shape[0] != positions.shape[0]:
        raise ValueError(f"nbrs must be (M, K) with M = {positions.shape[0]}, got {tuple(nb.shape)}")
    h = config.kernel_radius
    valid = nb >= 0
    xj = positions[nb.clamp(min=0)]  # (M, K, 3); padded slots masked below
    r2 = ((positions[:, None, :] - xj) ** 2).sum(-1)
    w = poly6_coefficient(h) * torch.clamp(h * h - r2, min=0.0) ** 3
    return (w * valid).sum(1)


def density_loss(positions: torch.Tensor, nbrs, config: PBFConfig, one_sided: bool = False) -> torch.Tensor:
    """FluidNexus's gas-constraint loss ``mean((rho / rho0 - 1)^2)`` (its ``l2_loss`` of the density
    ratio against 1), a differentiable scalar. ``one_sided=True`` penalises only compression
    (``clamp(rho / rho0 - 1, min=0)``), leaving the sparse free surface alone."""
    err = density_torch(positions, nbrs, config) / config.rest_density - 1.0
    if one_sided:
        err = torch.clamp(err, min=0.0)
    if err.numel() == 0:
        return positions.sum() * 0.0
    return (err**2).mean()


# ---------------------------------------------------------------------------------------------
# Scale, visual velocity, buoyancy parameter
# ---------------------------------------------------------------------------------------------
def mean_density(positions: np.ndarray, config: PBFConfig) -> float:
    """Mean poly6 density of (M, 3) PBF-unit positions over :func:`neighbours` lists."""
    pos = check_points("positions", positions, allow_empty=False)
    nb = neighbours(pos, config.kernel_radius, config.max_neighbours)
    xj = pos[np.clip(nb, 0, None)].astype(np.float64)
    r2 = ((pos[:, None, :].astype(np.float64) - xj) ** 2).sum(-1)
    return float((_poly6_np(r2, config.kernel_radius) * (nb >= 0)).sum(1).mean())


def world_scale(points: np.ndarray, config: PBFConfig, rtol: float = 1e-3, max_iterations: int = 200) -> float:
    """Factor s (PBF units per world unit) at which ``s * points`` has mean density ``rest_density``.

    Mean density falls as s grows (every pair term W(s d) shrinks; monotonically while no list is
    truncated at ``max_neighbours``), from
    ``min(M, max_neighbours) W(0)`` when all points share one kernel to the self term ``W(0)``
    when none do; s is bracketed by doubling / halving from 1, then bisected in log s until the
    mean density is within ``rtol`` of rest (or the bracket is 1e-9 wide in log s). Raises
    ValueError when no s reaches rest density (too few points, or all coincident).
    """
    pts = check_points("points", points, allow_empty=False).astype(np.float64)
    target = config.rest_density
    w0 = poly6_peak(config.kernel_radius)
    most = min(len(pts), config.max_neighbours) * w0
    if not (w0 < target < most):
        raise ValueError(
            f"world_scale: {len(pts)} points reach densities between W(0) = {w0:.4g} and {most:.4g} only; "
            f"rest density {target} is out of reach (need more points or another kernel radius)"
        )
    centre = pts.mean(axis=0)  # density is translation invariant; centring keeps float32 exact
    dens = lambda s: mean_density(((pts - centre) * s).astype(np.float32), config)  # noqa: E731
    lo = hi = 1.0
    if dens(1.0) >= target:
        for _ in range(max_iterations):
            hi *= 2.0
            if dens(hi) < target:
                break
        else:
            raise ValueError("world_scale: density never falls to rest (points coincide)")
        lo = hi / 2.0
    else:
        for _ in range(max_iterations):
            lo /= 2.0
            if dens(lo) >= target:
                break
        else:
            raise ValueError("world_scale: density never rises to rest (points too far apart)")
        hi = lo * 2.0
    for _ in range(max_iterations):
        mid = math.sqrt(lo * hi)
        rho = dens(mid)
        if abs(rho / target - 1.0) < rtol or math.log(hi / lo) < 1e-9:
            return mid
        lo, hi = (mid, hi) if rho >= target else (lo, mid)
    return math.sqrt(lo * hi)


def kernel_interpolate(
    points: np.ndarray, particles: np.ndarray, values: np.ndarray, radius: float
) -> tuple[np.ndarray, np.ndarray]:
    """Values (M, 3) of the particles at points, FluidNexus's ``update_visual_particles``:
    ``u(p) = sum_j W(|p - x_j|) v_j / max(sum_j W, VELOCITY_WEIGHT_FLOOR)``, W = poly6 of the given
    radius (all particles within it, no ``max_neighbours`` cap; a cell grid). points (N, 3),
    particles, values (M, 3), same length units. Returns u (N, 3) float32, zero at points with no
    particle in reach, and the weight sum ``sum_j W`` (N,) float32, in 1 / length^3 (one particle
    at the point gives ``W(0)``)."""
    pts = check_points("points", points)
    src = check_points("particles", particles)
    vals = check_points("values", values)
    if vals.shape != src.shape:
        raise ValueError(f"values {vals.shape} must match particles {src.shape}")
    if radius <= 0:
        raise ValueError(f"kernel_interpolate: radius {radius} must be > 0")
    taichi_runtime.init()
    n = pts.shape[0]
    if n == 0 or src.shape[0] == 0:
        return np.zeros((n, 3), np.float32), np.zeros(n, np.float32)
    grid = Grid(src, radius)
    out = ti.ndarray(dtype=ti.f32, shape=(n, 3))
    weight = ti.ndarray(dtype=ti.f32, shape=(n,))
    interpolate_kernel(
        to_taichi(pts),
        grid.sources,
        to_taichi(vals),
        grid.sorted_idx,
        grid.sorted_keys,
        *grid._frame(),
        float(radius),
        poly6_coefficient(radius),
        out,
        weight,
    )
    return out.to_numpy(), weight.to_numpy()


def visual_velocity(points: np.ndarray, particles: np.ndarray, velocities: np.ndarray, radius: float) -> np.ndarray:
    """The physical particles' velocities (M, 3) at points (N, 3): :func:`kernel_interpolate`'s u."""
    return kernel_interpolate(points, particles, velocities, radius)[0]


def buoyancy_from_alpha(alpha: float, config: PBFConfig) -> float:
    """FluidNexus's gas factor alpha (force ``alpha * g``, ``g`` pointing down; -1.5 by default) as
    the upward acceleration :func:`step` takes: ``-alpha * config.gravity``."""
    return -float(alpha) * config.gravity


def buoyancy_from_unconstrained(raw: torch.Tensor, config: PBFConfig) -> torch.Tensor:
    """``buoyancy_min + (buoyancy_max - buoyancy_min) * sigmoid(raw)``: a learnable buoyancy kept
    inside its range (PBF units / s^2, upward)."""
    return config.buoyancy_min + (config.buoyancy_max - config.buoyancy_min) * torch.sigmoid(raw)


def buoyancy_to_unconstrained(buoyancy, config: PBFConfig) -> torch.Tensor:
    """Inverse of :func:`buoyancy_from_unconstrained`, for initialisation. Values at or beyond the
    range ends map to the logit of ``BUOYANCY_FRACTION_EPS`` (or 1 - it): finite, ~ +-13.8."""
    b = torch.as_tensor(buoyancy, dtype=torch.float32)
    frac = (b - config.buoyancy_min) / (config.buoyancy_max - config.buoyancy_min)  # max > min (config)
    frac = frac.clamp(BUOYANCY_FRACTION_EPS, 1.0 - BUOYANCY_FRACTION_EPS)
    return torch.log(frac) - torch.log1p(-frac)
