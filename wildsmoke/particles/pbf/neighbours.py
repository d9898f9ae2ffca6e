"""Neighbour search for the position-based fluid: a sorted uniform grid in taichi.

Cells of the kernel radius, particles sorted by cell key, each particle's neighbours within
``radius`` (at most ``max_neighbours``, -1 padded); also kernel interpolation at query points.
"""

import numpy as np
import torch

from wildsmoke.core import taichi_runtime
from wildsmoke.core.taichi_runtime import ti

# Total kernel weight below which visual velocity is not normalised (FluidNexus's EPSILON,
# paper's velocity eps): a point with no particle within the kernel radius gets zero velocity.
VELOCITY_WEIGHT_FLOOR = 1e-8

# Grid cells are this much wider than the search radius, so that float32 rounding of
# ``(x - lo) / cell`` can never put two points closer than the radius two cells apart.
CELL_PAD = 1e-3

# Grid cells along one axis at most (cell keys are int64: 3 * 21 bits). Particles spread wider
# than 2^21 kernel radii (a blown-up simulation) are an error, not a slow search.
MAX_CELLS_PER_AXIS = 2**21


# ---------------------------------------------------------------------------------------------
# Neighbour grid
# ---------------------------------------------------------------------------------------------
@ti.func
def _cell(p, lo, inv_cell, dims):
    """Cell coordinates of p, clamped into the grid (clamping only adds candidates)."""
    f = (p - lo) * inv_cell
    c = ti.math.ivec3(0, 0, 0)
    for a in ti.static(range(3)):
        c[a] = ti.cast(ti.min(ti.max(ti.floor(f[a]), 0.0), ti.cast(dims[a] - 1, ti.f32)), ti.i32)
    return c


@ti.func
def _key(c, dims):
    return (ti.cast(c[0], ti.i64) * dims[1] + c[1]) * dims[2] + c[2]


@ti.func
def _lower_bound(keys: ti.template(), m, key):
    lo = 0
    hi = m
    while lo < hi:
        mid = (lo + hi) // 2
        if keys[mid] < key:
            lo = mid + 1
        else:
            hi = mid
    return lo


@ti.kernel
def _cell_keys_kernel(
    pos: ti.types.ndarray(dtype=ti.f32, ndim=2),
    lox: ti.f32,
    loy: ti.f32,
    loz: ti.f32,
    inv_cell: ti.f32,
    nx: ti.i64,
    ny: ti.i64,
    nz: ti.i64,
    keys: ti.types.ndarray(dtype=ti.i64, ndim=1),
):
    lo = ti.math.vec3(lox, loy, loz)
    dims = ti.math.ivec3(ti.cast(nx, ti.i32), ti.cast(ny, ti.i32), ti.cast(nz, ti.i32))
    for i in range(pos.shape[0]):
        keys[i] = _key(_cell(row(pos, i), lo, inv_cell, dims), ti.Vector([nx, ny, nz], dt=ti.i64))


@ti.kernel
def _query_kernel(
    queries: ti.types.ndarray(dtype=ti.f32, ndim=2),
    sources: ti.types.ndarray(dtype=ti.f32, ndim=2),
    sorted_idx: ti.types.ndarray(dtype=ti.i32, ndim=1),
    sorted_keys: ti.types.ndarray(dtype=ti.i64, ndim=1),
    lox: ti.f32,
    loy: ti.f32,
    loz: ti.f32,
    inv_cell: ti.f32,
    nx: ti.i64,
    ny: ti.i64,
    nz: ti.i64,
    r2max: ti.f32,
    self_first: ti.i32,
    out: ti.types.ndarray(dtype=ti.i32, ndim=2),
    found: ti.types.ndarray(dtype=ti.i32, ndim=1),
):
    lo = ti.math.vec3(lox, loy, loz)
    dims = ti.math.ivec3(ti.cast(nx, ti.i32), ti.cast(ny, ti.i32), ti.cast(nz, ti.i32))
    dims64 = ti.Vector([nx, ny, nz], dt=ti.i64)
    m = sources.shape[0]
    k_max = out.shape[1]
    for q in range(queries.shape[0]):
        p = row(queries, q)
        n = 0
        if self_first:
            out[q, 0] = q
            n = 1
        c = _cell(p, lo, inv_cell, dims)
        for dx, dy, dz in ti.ndrange((-1, 2), (-1, 2), (-1, 2)):
            cc = c + ti.math.ivec3(dx, dy, dz)
            if cc[0] >= 0 and cc[0] < dims[0] and cc[1] >= 0 and cc[1] < dims[1] and cc[2] >= 0 and cc[2] < dims[2]:
                key = _key(cc, dims64)
                k = _lower_bound(sorted_keys, m, key)
                while k < m and sorted_keys[k] == key:
                    j = sorted_idx[k]
                    if self_first == 0 or j != q:
                        d = p - row(sources, j)
                        if d.dot(d) < r2max:
                            if n < k_max:
                                out[q, n] = j
                            n += 1
                    k += 1
        found[q] = n


@ti.kernel
def interpolate_kernel(
    queries: ti.types.ndarray(dtype=ti.f32, ndim=2),
    sources: ti.types.ndarray(dtype=ti.f32, ndim=2),
    values: ti.types.ndarray(dtype=ti.f32, ndim=2),
    sorted_idx: ti.types.ndarray(dtype=ti.i32, ndim=1),
    sorted_keys: ti.types.ndarray(dtype=ti.i64, ndim=1),
    lox: ti.f32,
    loy: ti.f32,
    loz: ti.f32,
    inv_cell: ti.f32,
    nx: ti.i64,
    ny: ti.i64,
    nz: ti.i64,
    h: ti.f32,
    c6: ti.f32,
    out: ti.types.ndarray(dtype=ti.f32, ndim=2),
    weight_out: ti.types.ndarray(dtype=ti.f32, ndim=1),
):
    lo = ti.math.vec3(lox, loy, loz)
    dims = ti.math.ivec3(ti.cast(nx, ti.i32), ti.cast(ny, ti.i32), ti.cast(nz, ti.i32))
    dims64 = ti.Vector([nx, ny, nz], dt=ti.i64)
    m = sources.shape[0]
    for q in range(queries.shape[0]):
        p = row(queries, q)
        acc = ti.math.vec3(0.0, 0.0, 0.0)
        wsum = 0.0
        c = _cell(p, lo, inv_cell, dims)
        for dx, dy, dz in ti.ndrange((-1, 2), (-1, 2), (-1, 2)):
            cc = c + ti.math.ivec3(dx, dy, dz)
            if cc[0] >= 0 and cc[0] < dims[0] and cc[1] >= 0 and cc[1] < dims[1] and cc[2] >= 0 and cc[2] < dims[2]:
                key = _key(cc, dims64)
                k = _lower_bound(sorted_keys, m, key)
                while k < m and sorted_keys[k] == key:
                    j = sorted_idx[k]
                    d = p - row(sources, j)
                    w = poly6(d.dot(d), h, c6)
                    acc += w * row(values, j)
                    wsum += w
                    k += 1
        v = acc / ti.max(wsum, VELOCITY_WEIGHT_FLOOR)  # no particle in reach: 0 / floor = 0
        for a in ti.static(range(3)):
            out[q, a] = v[a]
        weight_out[q] = wsum


class Grid:
    """Sources sorted by cell key; cells of side ``radius * (1 + CELL_PAD)``."""

    def __init__(self, sources: np.ndarray, radius: float):
        self.m = sources.shape[0]
        cell = float(radius) * (1.0 + CELL_PAD)
        self.lo = sources.min(axis=0).astype(np.float64) if self.m else np.zeros(3)
        extent = (sources.max(axis=0) - self.lo) if self.m else np.zeros(3)
        dims = np.floor(extent / cell).astype(np.int64) + 1
        if np.any(dims > MAX_CELLS_PER_AXIS):
            raise ValueError(
                f"particles span {extent.tolist()} PBF units, more than {MAX_CELLS_PER_AXIS} cells of "
                f"{cell:.3g} along an axis: the simulation has blown up or the scale is wrong"
            )
        self.dims = [int(d) for d in dims]
        self.inv_cell = 1.0 / cell  # radius > 0, checked by the callers
        self.sources = to_taichi(sources)
        keys = ti.ndarray(dtype=ti.i64, shape=(max(self.m, 1),))
        if self.m:
            _cell_keys_kernel(self.sources, *self._frame(), keys)
        keys_np = keys.to_numpy()[: self.m]
        order = np.argsort(keys_np, kind="stable").astype(np.int32)
        self.sorted_idx = to_taichi(order, ti.i32)
        self.sorted_keys = to_taichi(keys_np[order], ti.i64)

    def _frame(self):
        return (*[float(v) for v in self.lo], float(self.inv_cell), *self.dims)

    def query(self, queries_ti, n_queries: int, radius: float, max_neighbours: int, self_first: bool):
        out = to_taichi(np.full((n_queries, max_neighbours), -1, np.int32), ti.i32)
        found = ti.ndarray(dtype=ti.i32, shape=(max(n_queries, 1),))
        if n_queries and self.m:
            _query_kernel(
                queries_ti,
                self.sources,
                self.sorted_idx,
                self.sorted_keys,
                *self._frame(),
                float(radius) ** 2,
                int(self_first),
                out,
                found,
            )
        return out, found


def to_taichi(a: np.ndarray, dtype=ti.f32):
    """numpy -> taichi ndarray of the same shape (at least one row: taichi rejects empty shapes)."""
    shape = (max(a.shape[0], 1),) + a.shape[1:]
    nd = ti.ndarray(dtype=dtype, shape=shape)
    if a.shape[0]:
        nd.from_numpy(np.ascontiguousarray(a))
    return nd


def check_points(name: str, a, allow_empty: bool = True) -> np.ndarray:
    if torch.is_tensor(a):
        a = a.detach().cpu().numpy()
    a = np.asarray(a, dtype=np.float32)
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"{name} must be (N, 3), got shape {a.shape}")
    if not allow_empty and a.shape[0] == 0:
        raise ValueError(f"{name} is empty")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} has {int((~np.isfinite(a)).any(axis=1).sum())} non-finite rows")
    return a


def neighbours(positions: np.ndarray, radius: float, max_neighbours: int) -> np.ndarray:
    """Neighbour lists in a taichi cell grid.

    positions (M, 3) float32. Returns (M, max_neighbours) int32: row i starts with i itself, then
    every other particle j with ``|x_i - x_j| < radius`` (coincident particles included) in cell
    order, padded with -1. If more than ``max_neighbours`` qualify, the first found are kept (as
    torch_cluster's ``radius_graph(max_num_neighbors=...)`` does in FluidNexus).
    """
    pos = check_points("positions", positions)
    if radius <= 0 or max_neighbours < 1:
        raise ValueError(f"neighbours: radius {radius} must be > 0 and max_neighbours {max_neighbours} >= 1")
    taichi_runtime.init()
    m = pos.shape[0]
    if m == 0:
        return np.zeros((0, max_neighbours), np.int32)
    grid = Grid(pos, radius)
    out, _ = grid.query(grid.sources, m, radius, max_neighbours, self_first=True)
    return out.to_numpy()[:m]


@ti.func
def row(a: ti.template(), i):
    return ti.math.vec3(a[i, 0], a[i, 1], a[i, 2])


@ti.func
def poly6(r2, h, c):
    w = 0.0
    if r2 < h * h:
        w = c * (h * h - r2) ** 3
    return w
