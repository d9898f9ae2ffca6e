"""Differentiable splatting of grayscale 3D Gaussians (the 3DGS / gsplat method), fast on CPU.

Pure numerics (torch + taichi), no I/O. Two renderers with one set of rules:

- :func:`render`: float32, tile-binned; cost grows with the pixels each Gaussian covers.
- :func:`wildsmoke.render.splat.reference.render_reference`: float64, dense (every pixel x every Gaussian, torch autograd); slow,
  written to be obviously correct, and the yardstick of ``tests/test_splat.py``.

Cameras (see :mod:`wildsmoke.cameras`): ``c2w (C,4,4)`` camera-to-world, OpenGL (x right, y up,
looking along -z); ``K (C,3,3)`` in pixels (``fx = K[0,0]``, ``fy = K[1,1]``, ``cx = K[0,2]``,
``cy = K[1,2]``; skew ``K[0,1]`` is ignored). A world point ``X`` goes to ``x_c = R^T (X - C)``
(``R = c2w[:3,:3]``, ``C = c2w[:3,3]``), depth ``-z_c``, pixel ``u = fx x_c/(-z_c) + cx``
(column), ``v = cy - fy y_c/(-z_c)`` (row). Pixel ``(row i, col j)`` covers
``[j, j+1) x [i, i+1)``; it is shaded at its centre ``(j + 0.5, i + 0.5)``.

The rules (both renderers):

1. ``Sigma = R(q) diag(s^2) R(q)^T``, ``q`` normalised (a zero quaternion is the identity).
2. EWA: ``Sigma2D = J W Sigma W^T J^T + LOWPASS_PX2 I`` with ``J`` the Jacobian of the
   projection at the mean, its ``x/z`` and ``y/z`` clamped to ``JACOBIAN_CLAMP_MARGIN`` beyond
   the image (gsplat ``_torch_impl._persp_proj``). Gaussians with depth ``< NEAR`` are culled.
3. A Gaussian's footprint is its ``CUTOFF_SIGMA`` (3-sigma) ellipse ``d^T Sigma2D^-1 d <= 9``
   (``d`` = pixel centre - 2D mean). Inside it, ``alpha = min(MAX_ALPHA, o exp(-d^T Sigma2D^-1 d / 2))``;
   ``alpha < MIN_ALPHA`` is skipped.
4. Front to back by depth (ties: lower index first), ``T_0 = 1``; a Gaussian that would bring
   ``T`` below ``TRANSMITTANCE_THRESHOLD`` ends the pixel (it and all behind it are dropped).
   ``image = sum c_k alpha_k T_k`` (premultiplied radiance on black), ``alpha = 1 - T_final``.

The 3-sigma ellipse sits inside the square of radius 3 sqrt(larger eigenvalue) that 3DGS bins
by; the per-pixel ellipse test (rather than the tile) makes the result independent of tiling,
so that the dense reference can apply the same rules. :func:`project` also returns that radius.

Fast path (:func:`render`), gsplat-like:

- projection (means, scales, quats -> 2D means, conics, depths) in plain torch autograd;
- binning (no grad): each Gaussian's pixel rectangle in torch (its ellipse, shrunk to where
  ``alpha >= MIN_ALPHA`` can hold: ``q <= min(9, 2 ln(255 o))``); a taichi kernel lays out the
  (tile, Gaussian) pairs by a counting sort (count per tile, prefix sum, then each camera's
  Gaussians append themselves to their tiles in depth order);
- taichi kernels, one launch for all cameras, parallel over (camera, tile): each tile walks its
  Gaussians front to back and, per Gaussian, only the pixels of its ellipse (row spans, exp
  stepped by multiplication along a row), so the work is the covered pixels. The backward
  walks back to front recomputing ``T`` (3DGS) from the final transmittance and the last
  contributing pair of each pixel, and accumulates each pair's gradient (2D mean, conic,
  opacity, colour) in registers; a third kernel sums each Gaussian's pairs in a fixed order.
  No atomics: results are deterministic. autograd carries the 2D gradients through the
  projection (a ``torch.autograd.Function`` wraps the kernels).

On CUDA tensors the same path runs with taichi's CUDA arch (one thread per tile: correct, not
tuned; untested here). Taichi starts through :func:`wildsmoke.core.taichi_runtime.init` on
``torch.get_num_threads()`` threads.
"""

from dataclasses import dataclass

import torch
from torch import Tensor

from wildsmoke.core.taichi_runtime import init as _taichi_init
from wildsmoke.core.taichi_runtime import ti
from wildsmoke.render.splat.projection import (
    CUT_POWER,
    MAX_ALPHA,
    MIN_ALPHA,
    TRANSMITTANCE_THRESHOLD,
    Projection,
    check_inputs,
    project,
)

# ---------------------------------------------------------------------------------------------
# Fast path: tiling and safety margins (they change speed, never the result).
# ---------------------------------------------------------------------------------------------
TILE = 16  # px; a tile is one parallel task

# Opacities are floored here before the log of the opacity-aware cut (a zero opacity is culled).
OPACITY_LOG_FLOOR = 1e-30

# The opacity-aware cut ln(1 / (255 o)) is lowered by this before pixels are skipped with it:
# float32 exp() and the product o exp() are accurate to a few ulp, far inside 1e-3.
POWER_CUT_MARGIN = 1e-3

# A Gaussian's pixel rectangle (from Sigma2D) is grown by this fraction and these pixels, and
# the per-row spans (from the conic) by this fraction of q and these pixels: float32 conics
# carry the round-off of det(Sigma2D) (cancellation, bounded through the low-pass), and the
# per-pixel test, not the rectangle, decides.
EXTENT_REL_MARGIN = 1e-2

EXTENT_ABS_MARGIN = 0.25

SPAN_REL_MARGIN = 1e-2

SPAN_ABS_MARGIN = 0.25

# Floor of the conic's xx entry before the row span divides by it (conics of a 1e3-unit
# Gaussian seen from 1 unit are ~1e-10; float32's smallest normal is ~1e-38).
CONIC_FLOOR = 1e-30

# Pixel coordinates are clamped to +-this before float -> int casts (huge Gaussians).
COORD_CLAMP = 1e7

# Taichi's CPU backend (cpu_block_dim_adaptive, on by default) makes every parallel task 512 to
# 1024 loop items, which would run the ~64 tiles of a frame on one thread. The tile loops run
# 2^TASK_STRIDE_LOG2 items per tile instead (one works, the others skip: ~1 ns each), so that a
# task holds at most one tile and the threads take tiles dynamically. With adaptive blocks off
# (or on CUDA) a tile is one item and CPU_BLOCK_DIM / GPU_BLOCK_DIM items make a block.
TASK_STRIDE_LOG2 = 9

CPU_BLOCK_DIM = 1

GPU_BLOCK_DIM = 64


# ---------------------------------------------------------------------------------------------
# Fast path: binning. Pixel rectangles in torch (elementwise, no grad); the (tile, Gaussian)
# pairs are laid out by one taichi kernel: a count per tile, a prefix sum, then, per camera,
# the Gaussians in depth order append themselves to their tiles (a counting sort: depth order
# within each tile, deterministic, no sort of the pairs).
# ---------------------------------------------------------------------------------------------
@dataclass
class _Bins:
    tiles_x: int
    tiles_y: int
    n_pairs: int
    tile_start: Tensor  # (C*tiles_y*tiles_x + 1,) int32: pairs of tile t are [tile_start[t], tile_start[t+1])
    pair_gauss: Tensor  # (P,) int32: the Gaussian of each pair, depth order within a tile
    gauss_start: Tensor  # (C*N + 1,) int32: the pairs of (camera c, Gaussian g) are listed in
    pair_slot: Tensor  # (P,) int32:       pair_slot[gauss_start[c*N+g] : gauss_start[c*N+g+1]]
    aux: Tensor  # (C,N,3) float32: row half-extent (px), exponent cut, q of the row spans


VEC2, VEC4 = ti.types.vector(2, ti.f32), ti.types.vector(4, ti.f32)

VEC7, VEC10 = ti.types.vector(7, ti.f32), ti.types.vector(10, ti.f32)

IVEC4 = ti.types.vector(4, ti.i32)


def _task_block_dim() -> int:
    """Loop items per block (compile time): one tile per CPU task, GPU_BLOCK_DIM tiles per CUDA block."""
    return CPU_BLOCK_DIM if ti.lang.impl.current_cfg().arch == ti.cpu else GPU_BLOCK_DIM


def _task_shift() -> int:
    """log2 of the loop items per parallel task item (see TASK_STRIDE_LOG2)."""
    cfg = ti.lang.impl.current_cfg()
    return TASK_STRIDE_LOG2 if cfg.arch == ti.cpu and cfg.cpu_block_dim_adaptive else 0


@ti.kernel
def _bin_kernel(
    order: ti.types.ndarray(dtype=ti.i32, ndim=2),
    rect: ti.types.ndarray(dtype=IVEC4, ndim=2),
    gauss_start: ti.types.ndarray(dtype=ti.i32, ndim=1),
    tiles_x: ti.i32,
    tiles_y: ti.i32,
    shift: ti.i32,
    tile_start: ti.types.ndarray(dtype=ti.i32, ndim=1),
    cursor: ti.types.ndarray(dtype=ti.i32, ndim=1),
    pair_gauss: ti.types.ndarray(dtype=ti.i32, ndim=1),
    pair_slot: ti.types.ndarray(dtype=ti.i32, ndim=1),
):
    per_cam = tiles_x * tiles_y
    cams, n = order.shape[0], order.shape[1]
    for k in range(cams * per_cam):
        cursor[k] = 0
    for cam, g in rect:  # pairs per tile
        r = rect[cam, g]
        for ty in range(r[1], r[3] + 1):
            for tx in range(r[0], r[2] + 1):
                cursor[cam * per_cam + ty * tiles_x + tx] += 1  # atomic (ints: deterministic)
    ti.loop_config(serialize=True)
    for k in range(cams * per_cam + 1):  # exclusive prefix sum; cursor = start of each tile
        if k == 0:
            tile_start[0] = 0
        else:
            tile_start[k] = tile_start[k - 1] + cursor[k - 1]
            cursor[k - 1] = tile_start[k - 1]
    ti.loop_config(block_dim=ti.static(_task_block_dim()))
    for item in range(cams << shift):  # parallel over cameras (see TASK_STRIDE_LOG2)
        if item & ((1 << shift) - 1) == 0:
            cam = item >> shift
            for rank in range(n):  # depth order
                g = order[cam, rank]
                r = rect[cam, g]
                slot = gauss_start[cam * n + g]
                for ty in range(r[1], r[3] + 1):
                    for tx in range(r[0], r[2] + 1):
                        tile = cam * per_cam + ty * tiles_x + tx
                        pos = cursor[tile]
                        cursor[tile] = pos + 1
                        pair_gauss[pos] = g
                        pair_slot[slot] = pos
                        slot += 1


def _bin(proj: Projection, opacities: Tensor, width: int, height: int) -> _Bins:
    with torch.no_grad():
        cams, n = proj.depths.shape
        dev = proj.depths.device
        tiles_x, tiles_y = -(-width // TILE), -(-height // TILE)
        # Exponent cut: the footprint (-CUT_POWER) or, tighter, where o exp(power) >= MIN_ALPHA can hold.
        o = opacities.detach().float()
        power_cut = torch.clamp(
            -torch.log(torch.clamp(o / MIN_ALPHA, min=OPACITY_LOG_FLOOR)) - POWER_CUT_MARGIN, min=-CUT_POWER
        )  # (N,)
        q_max = torch.clamp(-2.0 * power_cut, min=0.0)
        cov = proj.cov2d.detach()
        # sqrt of >= 0: q_max >= 0 and the diagonal of Sigma2D >= LOWPASS_PX2.
        ext = torch.sqrt(q_max[None, :, None] * cov[..., 0::2]) * (1.0 + EXTENT_REL_MARGIN) + EXTENT_ABS_MARGIN
        mean = proj.means2d.detach()
        # Pixels whose centre (j + 0.5) lies in [mean - ext, mean + ext], in tiles.
        lo = torch.ceil(torch.clamp(mean - ext - 0.5, -COORD_CLAMP, COORD_CLAMP))
        hi = torch.floor(torch.clamp(mean + ext - 0.5, -COORD_CLAMP, COORD_CLAMP))
        size = torch.tensor([width, height], device=dev, dtype=lo.dtype)
        keep = proj.valid & ((hi >= 0) & (lo <= size - 1) & (lo <= hi)).all(-1) & (power_cut < 0)[None, :]
        lo_t = torch.div(torch.minimum(torch.clamp(lo, min=0), size - 1), TILE, rounding_mode="floor")
        hi_t = torch.div(torch.minimum(torch.clamp(hi, min=0), size - 1), TILE, rounding_mode="floor")
        hi_t = torch.where(keep[..., None], hi_t, lo_t - 1)  # culled: an empty rectangle
        rect = torch.cat([lo_t, hi_t], dim=-1).int().contiguous()  # (C,N,4): tx0, ty0, tx1, ty1
        span = hi_t - lo_t + 1
        counts = (span[..., 0] * span[..., 1]).reshape(-1).long()  # (C*N,) pairs per (camera, Gaussian)
        gauss_start = torch.cat([torch.zeros(1, dtype=torch.long, device=dev), torch.cumsum(counts, 0)])
        n_pairs = int(gauss_start[-1])
        tile_start = torch.zeros(cams * tiles_x * tiles_y + 1, dtype=torch.int32, device=dev)
        pair_gauss = torch.empty(n_pairs, dtype=torch.int32, device=dev)
        pair_slot = torch.empty(n_pairs, dtype=torch.int32, device=dev)
        gauss_start = gauss_start.int()
        if n_pairs > 0:
            order = torch.argsort(proj.depths.detach(), dim=1, stable=True).int()  # front to back, ties by index
            _bin_kernel(
                order,
                rect,
                gauss_start,
                tiles_x,
                tiles_y,
                _task_shift(),
                tile_start,
                torch.empty(cams * tiles_x * tiles_y, dtype=torch.int32, device=dev),
                pair_gauss,
                pair_slot,
            )
        aux = torch.stack(
            [ext[..., 1], power_cut[None].expand(cams, n), (q_max * (1.0 + SPAN_REL_MARGIN))[None].expand(cams, n)], dim=-1
        )
        return _Bins(tiles_x, tiles_y, n_pairs, tile_start, pair_gauss, gauss_start, pair_slot, aux.float())


# ---------------------------------------------------------------------------------------------
# Fast path: compositing kernels, parallel over (camera, tile). Per (camera, Gaussian):
# g2d = (u, v, A, B, C, row half-extent, exponent cut, q of the row spans, opacity, colour).
# Pixel state lives in tile-major arrays: pixel (i, j) of tile t at [t, (i - y0) * TILE + (j - x0)].
# Within a tile each Gaussian visits, row by row, the pixels of its ellipse q <= q_span; along
# a row exp(power) is stepped by multiplication (see _row_start).
# ---------------------------------------------------------------------------------------------
TILE_PIXELS = TILE * TILE


@ti.func
def _floor_i(x):
    """floor(x) as i32 (x clamped to +-COORD_CLAMP) without floorf: taichi targets baseline x86-64
    (SSE2), where ti.floor is a libm call."""
    xc = ti.math.clamp(x, -COORD_CLAMP, COORD_CLAMP)
    i = ti.cast(xc, ti.i32)  # truncates towards 0
    return ti.select(xc < ti.cast(i, ti.f32), i - 1, i)


@ti.func
def _ceil_i(x):
    """ceil(x) as i32 (x clamped to +-COORD_CLAMP), see _floor_i."""
    xc = ti.math.clamp(x, -COORD_CLAMP, COORD_CLAMP)
    i = ti.cast(xc, ti.i32)
    return ti.select(xc > ti.cast(i, ti.f32), i + 1, i)


@ti.func
def _row_start(dx, dy, ca, cb, cc):
    """exp(power) at the first pixel of a row span (dx, dy from the mean), and its ratio to the next.

    Along a row power(dx) = -(A dx^2 + C dy^2)/2 - B dx dy is quadratic, so exp(power) steps by
    multiplication: G(dx+1) = G(dx) r(dx), r(dx+1) = r(dx) exp(-A) (two products per pixel
    instead of an expf, the costliest part of the loop). The recurrence runs in float64 over
    at most TILE steps (relative error ~1e-14), starting inside the ellipse (no underflow),
    and the forward and backward kernels run the same one.
    """
    power = -0.5 * (ca * dx * dx + cc * dy * dy) - cb * dx * dy
    step = -ca * dx - 0.5 * ca - cb * dy
    return ti.exp(ti.cast(power, ti.f64)), ti.exp(ti.cast(step, ti.f64))


@ti.func
def _tile_box(t, per_cam, tiles_x, width, height):
    cam = t // per_cam
    k = t - cam * per_cam
    ty = k // tiles_x
    tx = k - ty * tiles_x
    x0, y0 = tx * TILE, ty * TILE
    return cam, x0, y0, ti.min(x0 + TILE, width), ti.min(y0 + TILE, height)


@ti.kernel
def _forward_kernel(
    g2d: ti.types.ndarray(dtype=VEC10, ndim=2),
    pair_gauss: ti.types.ndarray(dtype=ti.i32, ndim=1),
    tile_start: ti.types.ndarray(dtype=ti.i32, ndim=1),
    tiles_x: ti.i32,
    shift: ti.i32,
    out: ti.types.ndarray(dtype=VEC2, ndim=3),  # out: (image, alpha) per pixel
    state: ti.types.ndarray(dtype=VEC2, ndim=2),  # out: (T final, radiance); T < 0 marks a finished pixel
    last: ti.types.ndarray(dtype=ti.i32, ndim=2),  # out: last contributing pair, -1 for none
):
    height, width = out.shape[1], out.shape[2]
    per_cam = tiles_x * ((height + TILE - 1) // TILE)
    ti.loop_config(block_dim=ti.static(_task_block_dim()))
    for item in range((tile_start.shape[0] - 1) << shift):  # one tile per task (see TASK_STRIDE_LOG2)
        if item & ((1 << shift) - 1) == 0:
            t = item >> shift
            cam, x0, y0, x1, y1 = _tile_box(t, per_cam, tiles_x, width, height)
            for q in range(TILE_PIXELS):
                state[t, q] = ti.Vector([1.0, 0.0])
                last[t, q] = -1
            active = (x1 - x0) * (y1 - y0)
            for p in range(tile_start[t], tile_start[t + 1]):  # front to back
                if active == 0:
                    break
                gp = g2d[cam, pair_gauss[p]]
                mx, my, ca, cb, cc = gp[0], gp[1], gp[2], gp[3], gp[4]
                ey, pcut, qs, o, col = gp[5], gp[6], gp[7], gp[8], gp[9]
                inv_a = 1.0 / ti.max(ca, CONIC_FLOOR)
                det_q = ca * cc - cb * cb
                e_a = ti.exp(-ti.cast(ca, ti.f64))
                for i in range(ti.max(y0, _ceil_i(my - ey - 0.5)), ti.min(y1 - 1, _floor_i(my + ey - 0.5)) + 1):
                    dy = i + 0.5 - my
                    disc = ca * qs - det_q * dy * dy
                    if disc > 0.0:  # the row meets the ellipse q <= qs
                        xc = mx - cb * dy * inv_a
                        hw = ti.sqrt(disc) * inv_a + SPAN_ABS_MARGIN
                        j_lo = ti.max(x0, _ceil_i(xc - hw - 0.5))
                        j_hi = ti.min(x1 - 1, _floor_i(xc + hw - 0.5))
                        row = (i - y0) * TILE - x0
                        gauss, ratio = _row_start(j_lo + 0.5 - mx, dy, ca, cb, cc)
                        for j in range(j_lo, j_hi + 1):
                            s = state[t, row + j]
                            if s[0] > 0.0:
                                dx = j + 0.5 - mx
                                power = -0.5 * (ca * dx * dx + cc * dy * dy) - cb * dx * dy
                                if power >= pcut:
                                    alpha = ti.min(MAX_ALPHA, o * ti.cast(gauss, ti.f32))
                                    if alpha >= MIN_ALPHA:
                                        t_new = s[0] * (1.0 - alpha)
                                        if t_new < TRANSMITTANCE_THRESHOLD:  # the pixel ends before this Gaussian
                                            state[t, row + j][0] = -s[0]
                                            active -= 1
                                        else:
                                            state[t, row + j] = ti.Vector([t_new, s[1] + col * alpha * s[0]])
                                            last[t, row + j] = p
                            gauss *= ratio
                            ratio *= e_a
            for i in range(y0, y1):
                for j in range(x0, x1):
                    q = (i - y0) * TILE + (j - x0)
                    s = state[t, q]
                    t_final = ti.abs(s[0])
                    state[t, q][0] = t_final
                    out[cam, i, j] = ti.Vector([s[1], 1.0 - t_final])


@ti.kernel
def _backward_kernel(
    g2d: ti.types.ndarray(dtype=VEC10, ndim=2),
    pair_gauss: ti.types.ndarray(dtype=ti.i32, ndim=1),
    tile_start: ti.types.ndarray(dtype=ti.i32, ndim=1),
    tiles_x: ti.i32,
    shift: ti.i32,
    state: ti.types.ndarray(dtype=VEC2, ndim=2),  # from the forward: (T final, radiance)
    last: ti.types.ndarray(dtype=ti.i32, ndim=2),
    grad_out: ti.types.ndarray(dtype=VEC2, ndim=3),  # (dL/dimage, dL/dalpha) per pixel
    work: ti.types.ndarray(dtype=VEC4, ndim=2),  # scratch: (T, radiance behind, dL/dimage, dL/dalpha T final)
    pair_grad: ti.types.ndarray(dtype=VEC7, ndim=1),  # out: d/d(u, v, A, B, C, opacity, colour) per pair
):
    height, width = grad_out.shape[1], grad_out.shape[2]
    per_cam = tiles_x * ((height + TILE - 1) // TILE)
    ti.loop_config(block_dim=ti.static(_task_block_dim()))
    for item in range((tile_start.shape[0] - 1) << shift):  # one tile per task (see TASK_STRIDE_LOG2)
        if item & ((1 << shift) - 1) == 0:
            t = item >> shift
            cam, x0, y0, x1, y1 = _tile_box(t, per_cam, tiles_x, width, height)
            p_end = -1
            for i in range(y0, y1):
                for j in range(x0, x1):
                    q = (i - y0) * TILE + (j - x0)
                    t_final = state[t, q][0]
                    gr = grad_out[cam, i, j]
                    work[t, q] = ti.Vector([t_final, 0.0, gr[0], gr[1] * t_final])
                    p_end = ti.max(p_end, last[t, q])
            start = tile_start[t]
            for step in range(p_end - start + 1):  # back to front from the last contribution
                p = p_end - step
                gp = g2d[cam, pair_gauss[p]]
                mx, my, ca, cb, cc = gp[0], gp[1], gp[2], gp[3], gp[4]
                ey, pcut, qs, o, col = gp[5], gp[6], gp[7], gp[8], gp[9]
                inv_a = 1.0 / ti.max(ca, CONIC_FLOOR)
                det_q = ca * cc - cb * cb
                e_a = ti.exp(-ti.cast(ca, ti.f64))
                acc = ti.Vector([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
                for i in range(ti.max(y0, _ceil_i(my - ey - 0.5)), ti.min(y1 - 1, _floor_i(my + ey - 0.5)) + 1):
                    dy = i + 0.5 - my
                    disc = ca * qs - det_q * dy * dy
                    if disc > 0.0:
                        xc = mx - cb * dy * inv_a
                        hw = ti.sqrt(disc) * inv_a + SPAN_ABS_MARGIN
                        j_lo = ti.max(x0, _ceil_i(xc - hw - 0.5))
                        j_hi = ti.min(x1 - 1, _floor_i(xc + hw - 0.5))
                        row = (i - y0) * TILE - x0
                        gauss, ratio = _row_start(j_lo + 0.5 - mx, dy, ca, cb, cc)
                        for j in range(j_lo, j_hi + 1):
                            if p <= last[t, row + j]:
                                dx = j + 0.5 - mx
                                power = -0.5 * (ca * dx * dx + cc * dy * dy) - cb * dx * dy
                                if power >= pcut:
                                    g32 = ti.cast(gauss, ti.f32)
                                    o_g = o * g32
                                    alpha = ti.min(MAX_ALPHA, o_g)
                                    if alpha >= MIN_ALPHA:
                                        w = work[t, row + j]
                                        inv_1m = 1.0 / (1.0 - alpha)  # 1 - alpha >= 1 - MAX_ALPHA
                                        t_k = w[0] * inv_1m  # T in front of this Gaussian
                                        # d image / d alpha_k = c_k T_k - (radiance behind) / (1 - alpha_k);
                                        # d alpha_out / d alpha_k = T_final / (1 - alpha_k).
                                        dl_dalpha = w[2] * (col * t_k - w[1] * inv_1m) + w[3] * inv_1m
                                        work[t, row + j] = ti.Vector([t_k, w[1] + col * alpha * t_k, w[2], w[3]])
                                        acc[6] += w[2] * alpha * t_k
                                        if o_g < MAX_ALPHA:  # alpha not clamped: it depends on o and power
                                            dp = dl_dalpha * alpha  # d alpha / d power = alpha
                                            acc[0] += dp * (ca * dx + cb * dy)
                                            acc[1] += dp * (cc * dy + cb * dx)
                                            acc[2] += -0.5 * dp * dx * dx
                                            acc[3] += -dp * dx * dy
                                            acc[4] += -0.5 * dp * dy * dy
                                            acc[5] += dl_dalpha * g32
                            gauss *= ratio
                            ratio *= e_a
                pair_grad[p] = acc


@ti.kernel
def _reduce_kernel(
    gauss_start: ti.types.ndarray(dtype=ti.i32, ndim=1),
    pair_slot: ti.types.ndarray(dtype=ti.i32, ndim=1),
    pair_grad: ti.types.ndarray(dtype=VEC7, ndim=1),
    out: ti.types.ndarray(dtype=VEC7, ndim=1),
):
    for f in out:  # (camera, Gaussian): its pairs in a fixed order (deterministic, no atomics)
        acc = ti.Vector([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        for s in range(gauss_start[f], gauss_start[f + 1]):
            acc += pair_grad[pair_slot[s]]
        out[f] = acc


class _Composite(torch.autograd.Function):
    """Rules 3-4 on binned pairs: (means2d, conics, opacities, colors) -> (image, alpha)."""

    @staticmethod
    def forward(ctx, means2d: Tensor, conics: Tensor, opacities: Tensor, colors: Tensor, bins: _Bins, width: int, height: int):
        cams, n = means2d.shape[:2]
        dev = means2d.device
        tiles = cams * bins.tiles_x * bins.tiles_y
        per_gauss = torch.stack([opacities, colors], dim=-1)[None].expand(cams, n, 2)
        g2d = torch.cat([means2d, conics, bins.aux, per_gauss], dim=-1).contiguous()  # (C,N,10)
        out = torch.zeros(cams, height, width, 2, device=dev)
        state = torch.empty(tiles, TILE_PIXELS, 2, device=dev)
        last = torch.empty(tiles, TILE_PIXELS, dtype=torch.int32, device=dev)
        if bins.n_pairs > 0:
            _forward_kernel(g2d, bins.pair_gauss, bins.tile_start, bins.tiles_x, _task_shift(), out, state, last)
        ctx.save_for_backward(g2d, state, last)
        ctx.bins, ctx.shape = bins, (cams, n, height, width)
        return out[..., 0].contiguous(), out[..., 1].contiguous()

    @staticmethod
    def backward(ctx, grad_image: Tensor | None, grad_alpha: Tensor | None):
        g2d, state, last = ctx.saved_tensors
        bins, (cams, n, height, width) = ctx.bins, ctx.shape
        dev = g2d.device
        grads = torch.zeros(cams * n, 7, device=dev)
        if bins.n_pairs > 0 and (grad_image is not None or grad_alpha is not None):
            zeros = torch.zeros(cams, height, width, device=dev)
            grad_out = torch.stack(
                [zeros if grad_image is None else grad_image.float(), zeros if grad_alpha is None else grad_alpha.float()], dim=-1
            ).contiguous()
            pair_grad = torch.zeros(bins.n_pairs, 7, device=dev)  # pairs behind every pixel's end stay 0
            _backward_kernel(
                g2d,
                bins.pair_gauss,
                bins.tile_start,
                bins.tiles_x,
                _task_shift(),
                state,
                last,
                grad_out,
                torch.empty(*state.shape[:2], 4, device=dev),
                pair_grad,
            )
            _reduce_kernel(bins.gauss_start, bins.pair_slot, pair_grad, grads)
        grads = grads.reshape(cams, n, 7)
        return grads[..., 0:2], grads[..., 2:5], grads[..., 5].sum(0), grads[..., 6].sum(0), None, None, None


def render(
    means: Tensor,
    scales: Tensor,
    quats: Tensor,
    opacities: Tensor,
    colors: Tensor,
    c2w: Tensor,
    K: Tensor,
    width: int,
    height: int,
) -> tuple[Tensor, Tensor]:
    """Splat N grayscale Gaussians into C cameras (the rules of the module docstring).

    means (N,3) world; scales (N,3) std-devs in world units (> 0, already activated); quats
    (N,4) (w,x,y,z), any norm (zero -> identity); opacities (N,) in [0,1]; colors (N,) grey
    radiance; c2w (C,4,4) camera-to-world, OpenGL; K (C,3,3) pixels; width, height in pixels.

    Returns float32 ``image (C,H,W)`` (premultiplied radiance on black) and ``alpha (C,H,W)``
    (opacity), differentiable w.r.t. means, scales, quats, opacities and colors. Computed in
    float32 on the inputs' device.
    """
    n, cams, width, height = check_inputs("render", means, scales, quats, opacities, colors, c2w, K, width, height)
    _taichi_init(torch.get_num_threads())
    f32 = torch.float32
    proj = project(means.to(f32), scales.to(f32), quats.to(f32), c2w.to(f32), K.to(f32), width, height)
    opacities, colors = opacities.to(f32), colors.to(f32)
    bins = _bin(proj, opacities, width, height)
    return _Composite.apply(proj.means2d, proj.conics, opacities, colors, bins, width, height)
