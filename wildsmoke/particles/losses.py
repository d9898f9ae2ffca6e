"""Training losses for the particles (torch, differentiable). Images are (..., H, W) in [0, 1].

- :func:`photometric`: ``0.8 L1 + 0.2 (1 - SSIM)`` (FluidNexus / 3DGS), SSIM as in
  :func:`wildsmoke.core.metrics.ssim` (Gaussian window 11, sigma 1.5, peak 1) but on the padded
  image so every pixel counts.
- :func:`fft_loss`: the high-frequency loss of the paper's appendix A.7,
  ``mean|A - A^| + mean|wrap(phase - phase^)|`` over the 2D FFT bins.
- :func:`warmup`: ``min(1, iteration / warmup_iterations)``.
"""

import torch
import torch.nn.functional as F

from wildsmoke.core.metrics import SSIM_C1, SSIM_C2, SSIM_SIGMA, SSIM_WINDOW

L1_WEIGHT = 0.8  # FluidNexus: loss = 0.8 L1 + 0.2 D-SSIM
DSSIM_WEIGHT = 0.2
# Below this FFT amplitude (image units x pixels) the phase is undefined (atan2(0, 0)): such
# bins contribute no phase term, and the complex value is replaced before the angle is taken
# so that no NaN gradient flows. 1e-6 is far below one grey level (1/255) on one pixel.
AMPLITUDE_FLOOR = 1e-6
# |F| = sqrt(re^2 + im^2 + floor): sqrt'(0) is infinite, so a floor keeps the gradient finite.
MAGNITUDE_EPS = 1e-12


def _gaussian_window(device, dtype) -> torch.Tensor:
    x = torch.arange(SSIM_WINDOW, device=device, dtype=dtype) - SSIM_WINDOW // 2
    g = torch.exp(-0.5 * (x / SSIM_SIGMA) ** 2)
    return g / g.sum()  # sum > 0: the centre tap is 1


def ssim_map(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Per-pixel SSIM of images ``a``, ``b`` (..., H, W) of one shape, reflect-padded so the map has that shape.

    The Gaussian blurs are depthwise convolutions: every image is a channel of one batch (``groups``).
    """
    if a.shape != b.shape:
        raise ValueError(f"ssim_map: images of shapes {tuple(a.shape)} and {tuple(b.shape)}; expected one shape")
    shape = a.shape
    if a.numel() == 0:
        return torch.ones_like(a)  # no pixel: nothing differs
    a = a.reshape(1, -1, *shape[-2:])
    b = b.reshape(1, -1, *shape[-2:])
    images = a.shape[1]
    g = _gaussian_window(a.device, a.dtype)
    across, down = g.view(1, 1, 1, -1).expand(images, 1, 1, -1), g.view(1, 1, -1, 1).expand(images, 1, -1, 1)
    half = SSIM_WINDOW // 2
    pad_mode = "reflect" if min(shape[-2:]) > half else "replicate"

    def blur(x):
        x = F.pad(x, (half, half, half, half), mode=pad_mode)
        return F.conv2d(F.conv2d(x, across, groups=images), down, groups=images)

    ma, mb = blur(a), blur(b)
    va, vb, cab = blur(a * a) - ma**2, blur(b * b) - mb**2, blur(a * b) - ma * mb
    num = (2 * ma * mb + SSIM_C1) * (2 * cab + SSIM_C2)
    den = (ma**2 + mb**2 + SSIM_C1) * (va + vb + SSIM_C2)  # >= C1 * C2 > 0 up to rounding of va, vb
    return (num / den.clamp_min(SSIM_C1 * SSIM_C2)).reshape(shape)


def photometric(render: torch.Tensor, target: torch.Tensor, weight: torch.Tensor | None = None) -> torch.Tensor:
    """``0.8 L1 + 0.2 (1 - SSIM)`` of (V, H, W) images, each image times ``weight (V,)`` (default 1), summed over V."""
    if render.dim() == 2:
        render, target = render[None], target[None]
    per_image = L1_WEIGHT * (render - target).abs().mean(dim=(-2, -1)) + DSSIM_WEIGHT * (
        1.0 - ssim_map(render, target).mean(dim=(-2, -1))
    )
    if weight is not None:
        per_image = per_image * weight
    return per_image.sum()


def fft_loss(render: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Amplitude plus wrapped-phase L1 between the 2D FFTs of (..., H, W) images (appendix A.7).

    The phase difference is wrapped to [-pi, pi] (a phase of pi and -pi is the same); bins where
    either amplitude is below AMPLITUDE_FLOOR have no defined phase and add no phase term.
    """
    fr, ft = torch.fft.fft2(render), torch.fft.fft2(target)
    amp_r = torch.sqrt(fr.real**2 + fr.imag**2 + MAGNITUDE_EPS)
    amp_t = torch.sqrt(ft.real**2 + ft.imag**2 + MAGNITUDE_EPS)
    defined = (amp_r > AMPLITUDE_FLOOR) & (amp_t > AMPLITUDE_FLOOR)
    one = torch.ones_like(fr.real)
    # Replace undefined bins by 1 + 0j before atan2, so neither value nor gradient is NaN.
    pr = torch.atan2(torch.where(defined, fr.imag, 0 * one), torch.where(defined, fr.real, one))
    pt = torch.atan2(torch.where(defined, ft.imag, 0 * one), torch.where(defined, ft.real, one))
    diff = pr - pt
    wrapped = torch.atan2(torch.sin(diff), torch.cos(diff))
    phase = torch.where(defined, wrapped.abs(), 0 * one)
    return (amp_r - amp_t).abs().mean() + phase.mean()


def warmup(iteration: int, warmup_iterations: int) -> float:
    """Linear warm-up weight ``min(1, iteration / warmup_iterations)``; no warm-up when it is 0."""
    if warmup_iterations <= 0:
        return 1.0
    return min(1.0, iteration / warmup_iterations)


def quaternion_identity(count: int, device=None) -> torch.Tensor:
    """(count, 4) identity quaternions (w, x, y, z)."""
    q = torch.zeros(count, 4, device=device)
    q[:, 0] = 1.0
    return q


def inverse_sigmoid(x: torch.Tensor, eps: float = 1e-6) -> torch.Tensor:
    """logit(x) with x clamped into [eps, 1 - eps] (eps keeps log finite at 0 and 1)."""
    x = x.clamp(eps, 1.0 - eps)
    return torch.log(x / (1.0 - x))
