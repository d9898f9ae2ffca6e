"""The same smoke scheme written with PhiFlow (a test-only dependency), for cross-checks.

Closed box, cell size 1: density a ``CenteredGrid`` (zero-gradient), velocity a ``StaggeredGrid``
with zero extrapolation (PhiFlow stores only the interior faces then). Density advected by
``advect.mac_cormack`` (PhiFlow's limiter clips: our ``limiter="clamp"``), velocity by
``advect.semi_lagrangian``, as PhiFlow's smoke demos do (PhiFlow's MacCormack limiter on such a
staggered grid takes its bounds from the wrong faces next to a wall: at a face beside the x wall
it bounded the value to [0, 0] where the 8 faces around the back-traced point span [-0.55, 0], so
a velocity-MacCormack comparison would measure that instead of our solver), buoyancy
``dt * b * rho / rho_ref`` resampled onto the faces, and ``fluid.make_incompressible`` solved by CG
with the given tolerances, warm-started from the last pressure.
"""

import numpy as np
from phi import math
from phi.flow import CenteredGrid, Solve, StaggeredGrid, advect, dual, extrapolation, fluid, spatial
from phiml.backend._numpy_backend import NumPyBackend

_ravel_multi_index = NumPyBackend.ravel_multi_index


def _ravel_multi_index_int64(self, multi_index, shape, mode="undefined"):
    """phiml 1.16 casts the linear index of the (N, N) pressure matrix back to the int32 of its
    input, which overflows beyond 46,340 cells (a 36^3 grid fails, 64^3 cannot be built): keep int64."""
    return _ravel_multi_index(self, np.asarray(multi_index, np.int64), shape, mode)


NumPyBackend.ravel_multi_index = _ravel_multi_index_int64
COLD_RESTARTS: list[int] = []  # steps whose warm-started PhiFlow CG diverged and was redone from zero


def _staggered(u, v, w):
    faces = [math.tensor(q, spatial("x,y,z")) for q in (u[1:-1], v[:, 1:-1], w[:, :, 1:-1])]
    x, y, z = u.shape[0] - 1, v.shape[1] - 1, w.shape[2] - 1
    return StaggeredGrid(math.stack(faces, dual(vector="x,y,z")), 0, x=x, y=y, z=z)


def run(
    density: np.ndarray,
    u: np.ndarray,
    v: np.ndarray,
    w: np.ndarray,
    steps: int,
    dt: float,
    buoyancy: float,
    reference_density: float,
    rel_tol: float,
    abs_tol: float,
) -> np.ndarray:
    """Density (steps+1, X, Y, Z) from PhiFlow in float64 (in float32 its CG stalls above a 1e-5
    relative residual); faces as :class:`wildsmoke.simulate.eulerian.state.SmokeState` holds them."""
    math.set_global_precision(64)
    shape = density.shape
    smoke = CenteredGrid(
        math.tensor(density.astype(np.float64), spatial("x,y,z")), extrapolation.ZERO_GRADIENT, x=shape[0], y=shape[1], z=shape[2]
    )
    velocity = _staggered(*(q.astype(np.float64) for q in (u, v, w)))
    pressure = None
    out = [smoke.values.numpy("x,y,z")]
    for _ in range(steps):
        smoke, velocity = advect.mac_cormack(smoke, velocity, dt), advect.semi_lagrangian(velocity, velocity, dt)
        if buoyancy:
            lift = smoke * (0, dt * buoyancy / reference_density, 0)
            velocity = velocity + lift @ velocity
        try:
            velocity, pressure = fluid.make_incompressible(velocity, (), Solve("CG", rel_tol, abs_tol, x0=pressure))
        except math.Diverged:  # PhiFlow's warm-started CG "diverged" on some steps of the closed 64^3 box
            COLD_RESTARTS.append(len(out))  # (within 11-35 iterations); from zero it converges
            velocity, pressure = fluid.make_incompressible(velocity, (), Solve("CG", rel_tol, abs_tol))
        out.append(smoke.values.numpy("x,y,z"))
    return np.stack(out)
