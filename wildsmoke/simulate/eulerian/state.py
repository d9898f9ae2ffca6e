"""The Eulerian smoke solver's settings and state: a staggered MAC grid, in cells and video frames.

Density at cell centres (X,Y,Z); velocities on faces: ``u (X+1,Y,Z)``, ``v (X,Y+1,Z)``,
``w (X,Y,Z+1)``, cells per frame. See :mod:`wildsmoke.simulate.eulerian.solver` for a step.
"""

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import torch

from wildsmoke.core import taichi_runtime

if TYPE_CHECKING:
    from wildsmoke.simulate.eulerian.pressure import Projection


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
        for name, value, allowed in (
            ("boundary", self.boundary, BOUNDARIES),
            ("limiter", self.limiter, LIMITERS),
            ("advection", self.advection, ADVECTIONS),
            ("velocity_advection", self.velocity_advection, ADVECTIONS),
            ("preconditioner", self.preconditioner, PRECONDITIONERS),
        ):
            if value not in allowed:
                raise ValueError(f"SolverConfig.{name} is {value!r}; expected one of {list(allowed)}")
        checks = {
            "cg_rel_tol": self.cg_rel_tol > 0,
            "cg_abs_tol": self.cg_abs_tol >= 0,
            "cg_max_iterations": self.cg_max_iterations >= 1,
            "max_cfl": self.max_cfl > 0,
        }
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
# Step and driver
# ---------------------------------------------------------------------------------------------
def solver_device() -> torch.device:
    return torch.device("cuda" if taichi_runtime.init() == "cuda" else "cpu")
