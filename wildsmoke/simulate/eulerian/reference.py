"""Plain numpy float64 versions of :mod:`wildsmoke.eulerian`'s operators, for the tests.

Same grid layout, boundaries and formulas, written for clarity: trilinear sampling by explicit
corner loops, and the pressure solved exactly (a dense least-squares solve of the assembled
matrix, so only for small grids) instead of by CG. Arrays: density (X,Y,Z), faces u (X+1,Y,Z),
v (X,Y+1,Z), w (X,Y,Z+1).
"""

import itertools

import numpy as np

from wildsmoke.simulate.eulerian.advection import CENTRE_OFFSET, FACE_OFFSETS, SAMPLE_MARGIN
from wildsmoke.simulate.eulerian.forces import DENSITY_FLOOR

# The dense pressure matrix has (X Y Z)^2 entries; beyond this many cells the reference refuses.
MAX_REFERENCE_CELLS = 4096


def sample(q: np.ndarray, points: np.ndarray, ghost_zero: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Trilinear values of q at continuous indices ``points (..., 3)``, and the min / max of the 8 corners."""
    shape = np.array(q.shape)
    points = np.clip(points, -SAMPLE_MARGIN, shape - 1 + SAMPLE_MARGIN)
    base = np.floor(points).astype(np.int64)
    frac = points - base
    value = np.zeros(points.shape[:-1])
    lo = np.full(points.shape[:-1], np.inf)
    hi = np.full(points.shape[:-1], -np.inf)
    for corner in itertools.product((0, 1), repeat=3):
        idx = base + np.array(corner)
        inside = np.all((idx >= 0) & (idx < shape), axis=-1)
        clamped = np.clip(idx, 0, shape - 1)
        fetched = q[clamped[..., 0], clamped[..., 1], clamped[..., 2]]
        if ghost_zero:
            fetched = np.where(inside, fetched, 0.0)
        weight = np.prod(np.where(np.array(corner) == 1, frac, 1.0 - frac), axis=-1)
        value += weight * fetched
        lo, hi = np.minimum(lo, fetched), np.maximum(hi, fetched)
    return value, lo, hi


def _positions(shape: tuple[int, ...], offset) -> np.ndarray:
    grids = np.meshgrid(*[np.arange(n, dtype=np.float64) for n in shape], indexing="ij")
    return np.stack(grids, axis=-1) + np.array(offset)


def velocity_at(u, v, w, x: np.ndarray, ghost_zero: bool) -> np.ndarray:
    return np.stack([sample(q, x - np.array(FACE_OFFSETS[a]), ghost_zero)[0] for a, q in enumerate((u, v, w))], axis=-1)


def advect_field(q, u, v, w, dt: float, offset, ghost_q: bool, ghost_vel: bool, advection: str, limiter: str) -> np.ndarray:
    x = _positions(q.shape, offset)
    vel = velocity_at(u, v, w, x, ghost_vel)
    forward, lo, hi = sample(q, x - dt * vel - np.array(offset), ghost_q)
    if advection == "semi_lagrangian":
        return forward
    back, _, _ = sample(forward, x + dt * vel - np.array(offset), ghost_q)
    corrected = forward + 0.5 * (q - back)
    if limiter == "clamp":
        return np.clip(corrected, lo, hi)
    return np.where((corrected < lo) | (corrected > hi), forward, corrected)


def advect(
    density,
    u,
    v,
    w,
    dt: float,
    boundary: str,
    advection: str = "maccormack",
    limiter: str = "revert",
    velocity_advection: str | None = None,
):
    """(density, u, v, w) after one advection by the given velocity (``velocity_advection`` defaults to ``advection``)."""
    ghost_density, ghost_velocity = (True, False) if boundary == "open" else (False, True)
    out = [advect_field(density, u, v, w, dt, CENTRE_OFFSET, ghost_density, ghost_velocity, advection, limiter)]
    for axis, q in enumerate((u, v, w)):
        out.append(
            advect_field(
                q, u, v, w, dt, FACE_OFFSETS[axis], ghost_velocity, ghost_velocity, velocity_advection or advection, limiter
            )
        )
    return tuple(out)


def close_walls(u, v, w):
    """Faces with zero normal velocity on the six walls."""
    u, v, w = u.copy(), v.copy(), w.copy()
    u[[0, -1]], v[:, [0, -1]], w[:, :, [0, -1]] = 0.0, 0.0, 0.0
    return u, v, w


def buoyancy(v, density, dt: float, buoyancy_value: float, reference_density: float) -> np.ndarray:
    padded = np.concatenate([density[:, :1], density, density[:, -1:]], axis=1)
    rho_face = 0.5 * (padded[:, :-1] + padded[:, 1:])
    return v + dt * buoyancy_value / max(reference_density, DENSITY_FLOOR) * rho_face


def force(q, axis: int, increment: float, centre=None, radius: float | None = None) -> np.ndarray:
    """q + increment on every face of component ``axis`` (or within ``radius`` of ``centre``)."""
    if centre is None:
        return q + increment
    x = _positions(q.shape, FACE_OFFSETS[axis])
    return q + increment * (np.linalg.norm(x - np.array(centre), axis=-1) <= radius)


def obstacle(density, u, v, w, solid: np.ndarray):
    """Zero density in solid cells and zero velocity on faces touching one."""
    solid = solid.astype(bool)
    density = np.where(solid, 0.0, density)
    out = []
    for axis, q in enumerate((u, v, w)):
        pad = [(0, 0)] * 3
        pad[axis] = (1, 1)
        padded = np.pad(solid, pad)
        lower = [slice(None)] * 3
        upper = [slice(None)] * 3
        lower[axis], upper[axis] = slice(None, -1), slice(1, None)
        touches = padded[tuple(lower)] | padded[tuple(upper)]
        out.append(np.where(touches, 0.0, q))
    return (density, *out)


def project(u, v, w, boundary: str, solid: np.ndarray | None = None):
    """Exactly divergence-free faces and the pressure (least-squares solve of A p = -div u)."""
    shape = u.shape[0] - 1, v.shape[1] - 1, w.shape[2] - 1
    cells = int(np.prod(shape))
    if cells > MAX_REFERENCE_CELLS:
        raise ValueError(f"project: {cells} cells; the dense reference takes at most {MAX_REFERENCE_CELLS}")
    fluid = np.ones(shape, bool) if solid is None else ~solid.astype(bool)
    open_sides = boundary == "open"
    rhs = -(np.diff(u, axis=0) + np.diff(v, axis=1) + np.diff(w, axis=2))
    rhs = np.where(fluid, rhs, 0.0)
    if not open_sides:
        rhs = np.where(fluid, rhs - rhs[fluid].mean(), 0.0)
    index = np.arange(cells).reshape(shape)
    matrix = np.zeros((cells, cells))
    for c in itertools.product(*[range(n) for n in shape]):
        if not fluid[c]:
            matrix[index[c], index[c]] = 1.0  # solid cells: p = 0
            continue
        for axis in range(3):
            for sign in (-1, 1):
                n = list(c)
                n[axis] += sign
                n = tuple(n)
                if all(0 <= n[a] < shape[a] for a in range(3)):
                    if fluid[n]:
                        matrix[index[c], index[c]] += 1.0
                        matrix[index[c], index[n]] -= 1.0
                elif open_sides:
                    matrix[index[c], index[c]] += 1.0
    pressure = np.linalg.lstsq(matrix, rhs.ravel(), rcond=None)[0].reshape(shape)
    out = []
    for axis, q in enumerate((u, v, w)):
        pad = [(0, 0)] * 3
        pad[axis] = (1, 1)
        p_padded = np.pad(pressure, pad)  # ghost pressure 0 (used only where the side is open)
        node = np.pad(fluid, pad, constant_values=open_sides)  # ghosts are nodes only on open sides
        lower = [slice(None)] * 3
        upper = [slice(None)] * 3
        lower[axis], upper[axis] = slice(None, -1), slice(1, None)
        both = node[tuple(lower)] & node[tuple(upper)]
        out.append(np.where(both, q - (p_padded[tuple(upper)] - p_padded[tuple(lower)]), q))
    return (*out, pressure)
