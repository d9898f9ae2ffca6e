"""The rules both splatting renderers share (see :mod:`wildsmoke.render.splat.tiles`): EWA projection in torch.

Gaussians (means (N,3), scales (N,3) std-dev, quats (N,4) (w, x, y, z), opacities (N,),
colours (N,)) seen by cameras ``c2w (C,4,4)`` OpenGL and ``K (C,3,3)`` px (the convention of
:mod:`wildsmoke.core.geometry`): ``Sigma = R(q) diag(s^2) R(q)^T``; ``Sigma2D = J W Sigma W^T
J^T + LOWPASS_PX2 I`` with the Jacobian's ``x/z``, ``y/z`` clamped ``JACOBIAN_CLAMP_MARGIN``
beyond the image; depth ``< NEAR`` culled; the footprint is the ``CUTOFF_SIGMA`` ellipse.
"""

import operator
from dataclasses import dataclass

import torch
from torch import Tensor

# ---------------------------------------------------------------------------------------------
# Rules (shared by render and render_reference).
# ---------------------------------------------------------------------------------------------
# EWA low-pass (px^2) added to the diagonal of every 2D covariance (3DGS, gsplat eps2d): a
# Gaussian smaller than a pixel still covers about one pixel, and det(Sigma2D) >= 0.09.
LOWPASS_PX2 = 0.3

# Floor of det(Sigma2D) before it is inverted. With the low-pass the determinant of a PSD
# covariance is >= LOWPASS_PX2^2 = 0.09, so this only guards round-off (gsplat clamps at 1e-10).
DET_MIN = 1e-10

# Gaussians nearer than this to the camera plane (depth -z_c, world units) are culled; their
# depth is replaced by 1 before any division so that values and gradients stay finite.
NEAR = 0.01

# The projection Jacobian's x/z and y/z are clamped to the image's field of view plus this
# fraction of its half-width (gsplat: 1.3 tan(fov/2)), so that Gaussians far off-screen do not
# get huge, badly linearised footprints.
JACOBIAN_CLAMP_MARGIN = 0.3

# Focal lengths (px) are floored here where the field of view divides by them (as
# wildsmoke.core.geometry.MIN_FOCAL_PX); the projection itself multiplies by the focal as given.
FOCAL_FLOOR_PX = 1e-3

# Floor of ((a + c)/2)^2 - det under the square root of the larger eigenvalue (gsplat 0.01;
# px^4): the radius of a round Gaussian is not differentiated through sqrt(0).
EIGEN_GAP_FLOOR = 0.01

# Footprint: Gaussians end at this many standard deviations (their 3-sigma ellipse).
CUTOFF_SIGMA = 3.0

CUT_POWER = 0.5 * CUTOFF_SIGMA**2  # the exponent -d^T Sigma^-1 d / 2 at the footprint's edge

# Opacity of one Gaussian at one pixel is at most this (3DGS 0.99): 1 - alpha >= 0.01 is divided
# by in the backward pass, and one Gaussian never makes a pixel opaque on its own.
MAX_ALPHA = 0.99

# Contributions below this (one 8-bit step) are skipped (3DGS).
MIN_ALPHA = 1.0 / 255.0

# A pixel ends when its transmittance would fall below this (3DGS): T_final >= 1e-4, so the
# backward's recovery T_k = T_{k+1} / (1 - alpha_k) never starts from an underflowed 0.
TRANSMITTANCE_THRESHOLD = 1e-4

# Quaternions are divided by max(|q|, QUAT_NORM_FLOOR); a zero quaternion stays zero and gives
# the identity rotation (the rotation is quadratic in q, so its gradient there is 0, not NaN).
QUAT_NORM_FLOOR = 1e-12


# ---------------------------------------------------------------------------------------------
# Input checks (once, at the public boundary).
# ---------------------------------------------------------------------------------------------
def _shape(t: Tensor) -> tuple[int, ...]:
    return tuple(t.shape)


def check_inputs(who: str, means, scales, quats, opacities, colors, c2w, K, width, height) -> tuple[int, int, int, int]:
    tensors = {"means": means, "scales": scales, "quats": quats, "opacities": opacities, "colors": colors, "c2w": c2w, "K": K}
    for name, t in tensors.items():
        if not isinstance(t, Tensor):
            raise TypeError(f"{who}: {name} is a {type(t).__name__}: expected a torch.Tensor")
        if not t.is_floating_point():
            raise TypeError(f"{who}: {name} has dtype {t.dtype}: expected a floating-point tensor")
        if t.device != means.device:
            raise ValueError(f"{who}: {name} is on {t.device} but means is on {means.device}")
    if means.ndim != 2 or means.shape[1] != 3:
        raise ValueError(f"{who}: means has shape {_shape(means)}: expected (N, 3)")
    n = means.shape[0]
    for name, t, tail in (("scales", scales, (3,)), ("quats", quats, (4,)), ("opacities", opacities, ()), ("colors", colors, ())):
        if _shape(t) != (n, *tail):
            raise ValueError(f"{who}: {name} has shape {_shape(t)}: expected {(n, *tail)} (N = {n} from means)")
    if c2w.ndim != 3 or c2w.shape[1:] != (4, 4):
        raise ValueError(f"{who}: c2w has shape {_shape(c2w)}: expected (C, 4, 4)")
    cams = c2w.shape[0]
    if _shape(K) != (cams, 3, 3):
        raise ValueError(f"{who}: K has shape {_shape(K)}: expected {(cams, 3, 3)} (C = {cams} from c2w)")
    try:
        w, h = operator.index(width), operator.index(height)
    except TypeError:
        raise TypeError(f"{who}: width, height = {width!r}, {height!r}: expected integers") from None
    if w <= 0 or h <= 0:
        raise ValueError(f"{who}: width, height = {w}, {h}: expected positive")
    return n, cams, w, h


# ---------------------------------------------------------------------------------------------
# Projection (plain torch; float32 for render, float64 for the reference).
# ---------------------------------------------------------------------------------------------
@dataclass
class Projection:
    """Per camera and Gaussian: shapes ``(C, N, ...)``."""

    means2d: Tensor  # (C,N,2) px (u = column, v = row)
    conics: Tensor  # (C,N,3) (A, B, C) of Sigma2D^-1 = [[A, B], [B, C]]
    cov2d: Tensor  # (C,N,3) (a, b, c) of Sigma2D = [[a, b], [b, c]], low-pass included
    depths: Tensor  # (C,N) -z_c, world units
    radii: Tensor  # (C,N) 3 sqrt(larger eigenvalue of Sigma2D), px; 0 where culled
    valid: Tensor  # (C,N) bool: depth >= NEAR


def quat_to_rotmat(quats: Tensor) -> Tensor:
    """(N,3,3) rotations of (N,4) (w,x,y,z) quaternions of any norm; zero -> identity."""
    sq = (quats * quats).sum(-1, keepdim=True)
    q = quats * torch.rsqrt(torch.clamp(sq, min=QUAT_NORM_FLOOR**2))
    w, x, y, z = q.unbind(-1)
    return torch.stack(
        [
            1 - 2 * (y * y + z * z),
            2 * (x * y - w * z),
            2 * (x * z + w * y),
            2 * (x * y + w * z),
            1 - 2 * (x * x + z * z),
            2 * (y * z - w * x),
            2 * (x * z - w * y),
            2 * (y * z + w * x),
            1 - 2 * (x * x + y * y),
        ],
        dim=-1,
    ).reshape(*quats.shape[:-1], 3, 3)


def project(means: Tensor, scales: Tensor, quats: Tensor, c2w: Tensor, K: Tensor, width: int, height: int) -> Projection:
    """EWA projection of 3D Gaussians into C cameras (rules 1-2 of the module docstring).

    Differentiable w.r.t. means, scales, quats; computed in the dtype of ``means`` (no checks:
    :func:`render` and :func:`render_reference` check their inputs).
    """
    rot = quat_to_rotmat(quats)  # (N,3,3)
    m = rot * scales[:, None, :]  # M = R diag(s), Sigma = M M^T
    r_c2w, centre = c2w[:, :3, :3], c2w[:, :3, 3]
    # OpenCV-style camera frame (x right, y down, z forward): t = diag(1,-1,-1) R^T (X - C).
    # Written elementwise (broadcast and sum) rather than as batches of 3x3 matmuls: faster on CPU.
    flip = torch.tensor([1.0, -1.0, -1.0], dtype=means.dtype, device=means.device)
    w2c = r_c2w.transpose(-1, -2) * flip[None, :, None]  # (C,3,3)
    rel = means[None] - centre[:, None]  # (C,N,3)
    t = (w2c[:, None, :, :] * rel[:, :, None, :]).sum(-1)  # (C,N,3)

    depth = t[..., 2]
    valid = depth >= NEAR
    tz = torch.where(valid, depth, torch.ones_like(depth))  # culled: no division by ~0
    fx, fy = K[:, 0, 0, None], K[:, 1, 1, None]  # (C,1)
    cx, cy = K[:, 0, 2, None], K[:, 1, 2, None]
    xz, yz = t[..., 0] / tz, t[..., 1] / tz
    u = fx * xz + cx
    v = fy * yz + cy
    # Jacobian at the mean, x/z and y/z clamped to the field of view plus a margin (gsplat).
    inv_fx, inv_fy = 1.0 / torch.clamp(fx, min=FOCAL_FLOOR_PX), 1.0 / torch.clamp(fy, min=FOCAL_FLOOR_PX)
    tan_x, tan_y = 0.5 * width * inv_fx, 0.5 * height * inv_fy
    lim_x_pos = (width - cx) * inv_fx + JACOBIAN_CLAMP_MARGIN * tan_x
    lim_x_neg = cx * inv_fx + JACOBIAN_CLAMP_MARGIN * tan_x
    lim_y_pos = (height - cy) * inv_fy + JACOBIAN_CLAMP_MARGIN * tan_y
    lim_y_neg = cy * inv_fy + JACOBIAN_CLAMP_MARGIN * tan_y
    xz_j = torch.clamp(xz, min=-lim_x_neg, max=lim_x_pos)
    yz_j = torch.clamp(yz, min=-lim_y_neg, max=lim_y_pos)
    # Rows of J W: J = [[fx/z, 0, -fx (x/z)/z], [0, fy/z, -fy (y/z)/z]].
    w0, w1, w2 = w2c[:, None, 0, :], w2c[:, None, 1, :], w2c[:, None, 2, :]  # (C,1,3)
    j0 = (fx / tz)[..., None] * (w0 - xz_j[..., None] * w2)  # (C,N,3)
    j1 = (fy / tz)[..., None] * (w1 - yz_j[..., None] * w2)
    # Sigma2D = (J W M)(J W M)^T: rows v_r = M^T (J W)_r.
    v0 = (m[None] * j0[..., :, None]).sum(-2)  # (C,N,3)
    v1 = (m[None] * j1[..., :, None]).sum(-2)
    a = (v0 * v0).sum(-1) + LOWPASS_PX2
    b = (v0 * v1).sum(-1)
    c = (v1 * v1).sum(-1) + LOWPASS_PX2
    det = torch.clamp(a * c - b * b, min=DET_MIN)
    conics = torch.stack([c / det, -b / det, a / det], dim=-1)
    with torch.no_grad():
        mid = 0.5 * (a + c)
        lam = mid + torch.sqrt(torch.clamp(mid * mid - det, min=EIGEN_GAP_FLOOR))  # >= LOWPASS_PX2 > 0
        radii = torch.where(valid, CUTOFF_SIGMA * torch.sqrt(lam), torch.zeros_like(lam))
    return Projection(torch.stack([u, v], dim=-1), conics, torch.stack([a, b, c], dim=-1), depth, radii, valid)
