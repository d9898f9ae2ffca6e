"""Eulerian smoke on a staggered (MAC) grid in taichi: the simulator that edits an asset. Pure numerics.

Grid layout (lengths in cells; time in the caller's unit, "s" below: the simulate stage steps in video
frames; velocity in cells / s):

- ``density (X, Y, Z)`` and ``pressure (X, Y, Z)`` at cell centres; cell ``(i, j, k)`` has its
  centre at ``(i + 0.5, j + 0.5, k + 0.5)``, the domain is ``[0, X] x [0, Y] x [0, Z]``.
- velocity on faces: ``u (X+1, Y, Z)`` at ``(i, j + 0.5, k + 0.5)``, ``v (X, Y+1, Z)`` at
  ``(i + 0.5, j, k + 0.5)``, ``w (X, Y, Z+1)`` at ``(i + 0.5, j + 0.5, k)``. y is up.

One :func:`step` of ``dt`` (split into substeps when the CFL number exceeds ``max_cfl``):

1. advect density and each velocity component (``advection``, ``velocity_advection``) by
   MacCormack (Selle et al. 2008, as PhiFlow's ``advect.mac_cormack``): ``q^ = SL(q, -dt)``,
   ``q~ = SL(q^, +dt)``, ``q' = q^ + (q - q~) / 2``,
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

:mod:`wildsmoke.simulate.eulerian.reference` holds a plain numpy float64 version of each operator that the
tests compare against. All fields are float32 torch tensors (on CUDA when taichi runs there). The
gathers (advection, obstacle, forces) are taichi kernels on ``ti.types.ndarray`` arguments; the
projection is torch: on these CPUs a taichi ndarray loop took 1.4 ms for a 64^3 ``d = z + b d``
that torch does in 0.03 ms, and CG is nothing but such sweeps.
"""

import math
import warnings
from dataclasses import replace

import numpy as np
import torch

from wildsmoke.simulate.eulerian.advection import advect, close_walls
from wildsmoke.simulate.eulerian.forces import apply_forces, apply_obstacle, sphere_mask
from wildsmoke.simulate.eulerian.pressure import Projection, project
from wildsmoke.simulate.eulerian.state import Effects, Setup, SmokeState, SolverConfig, StepStats, solver_device

# Total density (cells^3 x density units) below which a field counts as empty and its mass is
# not corrected (a ratio of two near-zero sums means nothing).
MASS_FLOOR = 1e-9

# The mass correction changes the density by at most this factor a step: a larger mismatch is a
# sign of something else (an outflow estimate far off), not of advection error.
MAX_MASS_SCALE = 1.1

# A step is never split into more substeps than this; beyond it :func:`step` warns and the CFL
# number of each substep stays above ``max_cfl``.
MAX_SUBSTEPS = 64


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
        warnings.warn(
            f"CFL {cfl:.3g} needs {substeps} substeps of max_cfl {setup.config.max_cfl}; taking "
            f"{MAX_SUBSTEPS} (CFL {cfl / MAX_SUBSTEPS:.3g} each): lower dt or the wind",
            RuntimeWarning,
            stacklevel=2,
        )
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
    return Setup(config=config, effects=effects, solid=solid, projection=Projection.build(shape, solid, config, solver_device()))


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
        raise ValueError(
            f"initial_state: density {density.shape} and velocity {velocity.shape} must be (X, Y, Z) and (X, Y, Z, 3)"
        )
    if not (np.isfinite(density).all() and np.isfinite(velocity).all()):
        raise ValueError("initial_state: density or velocity holds NaN or Inf")
    device = solver_device()
    u, v, w = (
        torch.as_tensor(np.ascontiguousarray(q), device=device) for q in faces_from_centres(velocity, setup.config.boundary)
    )
    state = SmokeState(
        density=torch.as_tensor(np.ascontiguousarray(density, dtype=np.float32), device=device),
        u=u,
        v=v,
        w=w,
        pressure=torch.zeros(density.shape, dtype=torch.float32, device=device),
    )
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
