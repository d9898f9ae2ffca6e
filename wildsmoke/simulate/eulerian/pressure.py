"""The pressure projection (torch): a 7-point Poisson operator, multigrid-preconditioned conjugate gradient.

Solid cells have zero normal velocity; open sides have zero pressure outside (``boundary``).
"""

import math
import warnings
from dataclasses import dataclass, replace

import torch

from wildsmoke.simulate.eulerian.state import SmokeState, SolverConfig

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

# Multigrid preconditioner: levels stop at this many cells (solved exactly there), Jacobi damping
# (2/3, the usual smoother weight for the 7-point Laplacian) and sweeps before / after the
# coarse correction.
MULTIGRID_COARSEST_CELLS = 512

MULTIGRID_DAMPING = 2.0 / 3.0

MULTIGRID_SMOOTHING = 2


# ---------------------------------------------------------------------------------------------
# Pressure projection (torch: stencils and reductions, where it beats taichi's ndarray loops)
# ---------------------------------------------------------------------------------------------
def _pad(q: torch.Tensor, value: float) -> torch.Tensor:
    """q (..., X, Y, Z) with ``value`` around its last three axes: (..., X+2, Y+2, Z+2)."""
    return torch.nn.functional.pad(q, (1, 1, 1, 1, 1, 1), value=value)


def _neighbour_sum(padded: torch.Tensor) -> torch.Tensor:
    """Sum of the six axis neighbours of each interior cell of a padded (..., X+2, Y+2, Z+2) array."""
    c = slice(1, -1)
    return (
        padded[..., 2:, c, c]
        + padded[..., :-2, c, c]
        + padded[..., c, 2:, c]
        + padded[..., c, :-2, c]
        + padded[..., c, c, 2:]
        + padded[..., c, c, :-2]
    )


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
        matrix = (fluid * (bottom.diag.double() * basis - _neighbour_sum(_pad(basis, 0.0))) / bottom.spacing**2).reshape(
            cells, cells
        )  # F (D - N) F: solid cells decoupled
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


def project(
    state: SmokeState, config: SolverConfig, solid: torch.Tensor | None = None, projection: Projection | None = None
) -> SmokeState:
    """Make the face velocities divergence-free; CG warm-started from ``state.pressure``.

    ``projection``: the operator and preconditioner for this grid and solid; built here from
    ``solid`` when None (``solid`` is not read otherwise).
    """
    if projection is None:
        projection = Projection.build(state.shape, solid, config, state.density.device)
    operator = projection.operator
    rhs = operator.remove_mean(-operator.fluid * divergence(state.u, state.v, state.w))
    pressure, iterations, residual, converged = _conjugate_gradient(projection, rhs, state.pressure * operator.fluid, config)
    node = _pad(operator.fluid, 1.0 if operator.open_sides else 0.0)  # pressure nodes: fluid cells and open ghosts
    p = _pad(pressure, 0.0)
    c = slice(1, -1)
    u = state.u - node[1:, c, c] * node[:-1, c, c] * (p[1:, c, c] - p[:-1, c, c])
    v = state.v - node[c, 1:, c] * node[c, :-1, c] * (p[c, 1:, c] - p[c, :-1, c])
    w = state.w - node[c, c, 1:] * node[c, c, :-1] * (p[c, c, 1:] - p[c, c, :-1])
    stats = replace(
        state.stats,
        cg_iterations=state.stats.cg_iterations + iterations,
        cg_residual=residual,
        cg_converged=state.stats.cg_converged and converged,
    )
    return replace(state, u=u, v=v, w=w, pressure=pressure, stats=stats)


def _conjugate_gradient(
    projection: Projection, rhs: torch.Tensor, x: torch.Tensor, config: SolverConfig
) -> tuple[torch.Tensor, int, float, bool]:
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
        warnings.warn(
            f"pressure CG stopped after {iterations} iterations at residual {residual:.3g} "
            f"(target {tolerance:.3g}); raise simulate.solver.cg_max_iterations or loosen cg_rel_tol",
            RuntimeWarning,
            stacklevel=3,
        )
    return x, iterations, residual, converged
