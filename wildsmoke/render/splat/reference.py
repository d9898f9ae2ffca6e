"""The dense float64 splatting reference: every pixel against every Gaussian, torch autograd.

Slow and written to be obviously correct: the yardstick of ``tests/test_splat.py`` for the fast
tiled renderer (:mod:`wildsmoke.render.splat.tiles`). Same rules (:mod:`wildsmoke.render.splat.projection`).
"""

import torch
from torch import Tensor
from torch.utils.checkpoint import checkpoint

from wildsmoke.render.splat.projection import CUT_POWER, MAX_ALPHA, MIN_ALPHA, TRANSMITTANCE_THRESHOLD, check_inputs, project

# The reference evaluates at most this many (Gaussian, pixel) pairs at once (memory; each chunk
# is recomputed in the backward through torch.utils.checkpoint).
REFERENCE_CHUNK_ELEMENTS = 1 << 20


# ---------------------------------------------------------------------------------------------
# Reference: dense, float64.
# ---------------------------------------------------------------------------------------------
def _composite_dense(
    means2d: Tensor, conics: Tensor, opacities: Tensor, colors: Tensor, keep: Tensor, px: Tensor, py: Tensor
) -> tuple[Tensor, Tensor]:
    """Rules 3-4 for N depth-sorted Gaussians at P pixel centres (px, py): (image (P,), alpha (P,))."""
    dx = px[None, :] - means2d[:, 0:1]  # (N,P)
    dy = py[None, :] - means2d[:, 1:2]
    a, b, c = conics[:, 0:1], conics[:, 1:2], conics[:, 2:3]
    power = -0.5 * (a * dx * dx + c * dy * dy) - b * dx * dy
    alpha = torch.clamp(opacities[:, None] * torch.exp(power), max=MAX_ALPHA)
    hit = keep[:, None] & (power >= -CUT_POWER) & (alpha >= MIN_ALPHA)
    alpha = torch.where(hit, alpha, torch.zeros_like(alpha))
    t_after = torch.cumprod(1.0 - alpha, dim=0)  # T after each Gaussian (1 - alpha >= 1 - MAX_ALPHA)
    t_before = torch.cat([torch.ones_like(t_after[:1]), t_after[:-1]], dim=0)
    # T is non-increasing, so "T after >= threshold" keeps exactly the Gaussians before the stop.
    weight = torch.where(t_after >= TRANSMITTANCE_THRESHOLD, alpha * t_before, torch.zeros_like(alpha))
    return (weight * colors[:, None]).sum(0), weight.sum(0)


def render_reference(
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
    """Slow, obviously correct float64 dense version of :func:`render` (same arguments, same rules).

    Every pixel x every Gaussian in torch autograd (in chunks of pixels recomputed in the
    backward, to bound memory). Returns float64 ``image (C,H,W)``, ``alpha (C,H,W)``.
    """
    n, cams, width, height = check_inputs("render_reference", means, scales, quats, opacities, colors, c2w, K, width, height)
    f64 = torch.float64
    means, scales, quats = means.to(f64), scales.to(f64), quats.to(f64)
    opacities, colors, c2w, K = opacities.to(f64), colors.to(f64), c2w.to(f64), K.to(f64)
    proj = project(means, scales, quats, c2w, K, width, height)
    ii, jj = torch.meshgrid(
        torch.arange(height, dtype=f64, device=means.device), torch.arange(width, dtype=f64, device=means.device), indexing="ij"
    )
    px, py = (jj + 0.5).reshape(-1), (ii + 0.5).reshape(-1)  # pixel centres
    chunk = max(1, REFERENCE_CHUNK_ELEMENTS // max(n, 1))
    images, alphas = [], []
    for cam in range(cams):
        order = torch.argsort(proj.depths[cam].detach(), stable=True)  # front to back, ties by index
        args = (proj.means2d[cam][order], proj.conics[cam][order], opacities[order], colors[order], proj.valid[cam][order])
        parts = [
            checkpoint(_composite_dense, *args, px[s : s + chunk], py[s : s + chunk], use_reentrant=False)
            for s in range(0, height * width, chunk)
        ]
        images.append(torch.cat([p[0] for p in parts]).reshape(height, width))
        alphas.append(torch.cat([p[1] for p in parts]).reshape(height, width))
    return torch.stack(images), torch.stack(alphas)
