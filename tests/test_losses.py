"""Training losses: photometric, FFT (zero amplitude is the hard case), warm-up."""

import numpy as np
import pytest
import torch

from wildsmoke.core.metrics import ssim
from wildsmoke.particles.losses import fft_loss, photometric, ssim_map, warmup


def test_photometric_is_zero_on_identical_images_and_weighted_per_image():
    a = torch.rand(3, 24, 24)
    assert float(photometric(a, a)) < 1e-6
    b = torch.rand(3, 24, 24)
    full = photometric(a, b, torch.ones(3))
    half = photometric(a, b, torch.tensor([1.0, 0.0, 0.0]))
    assert 0 < float(half) < float(full)


def test_ssim_map_agrees_with_the_metric_inside_the_valid_region():
    rng = np.random.default_rng(0)
    a = rng.random((32, 32)).astype(np.float32)
    b = np.clip(a + 0.1 * rng.standard_normal((32, 32)), 0, 1).astype(np.float32)
    ours = ssim_map(torch.as_tensor(a), torch.as_tensor(b))[5:-5, 5:-5].mean()
    assert abs(float(ours) - ssim(a, b)) < 1e-4


def test_fft_loss_zero_amplitude_gives_finite_values_and_gradients():
    for target in (torch.zeros(1, 16, 16), torch.rand(1, 16, 16)):
        render = torch.zeros(1, 16, 16, requires_grad=True)
        loss = fft_loss(render, target)
        loss.backward()
        assert torch.isfinite(loss) and torch.isfinite(render.grad).all()


def test_fft_loss_phase_is_wrapped_and_vanishes_on_identity():
    x = torch.rand(2, 16, 16)
    assert float(fft_loss(x, x)) < 1e-5
    # a sign flip keeps every amplitude and turns every phase by pi (wrapped: exactly pi)
    assert abs(float(fft_loss(-x, x)) - np.pi) < 1e-3


def test_fft_loss_decreases_under_gradient_descent():
    # Seeded: over 40 seeds the loss fell to 0.13-0.47 of its first value; unseeded draws left
    # the wrapped phase term in a local minimum now and then (0.50 once in CI)
    generator = torch.Generator().manual_seed(0)
    target = torch.rand(1, 16, 16, generator=generator)
    # (from exactly zero the amplitude has no gradient direction: start from a faint image)
    render = (0.01 * torch.rand(1, 16, 16, generator=generator)).requires_grad_(True)
    opt = torch.optim.Adam([render], lr=0.02)
    first = None
    for _ in range(100):
        opt.zero_grad()
        loss = fft_loss(render, target)
        loss.backward()
        opt.step()
        first = first if first is not None else float(loss.detach())
    assert float(loss.detach()) < 0.5 * first


def test_warmup_is_linear_then_one():
    assert warmup(0, 100) == 0.0 and warmup(50, 100) == 0.5 and warmup(500, 100) == 1.0 and warmup(3, 0) == 1.0


def test_ssim_map_of_a_batch_is_the_map_of_each_image():
    g = torch.Generator().manual_seed(2)
    a, b = torch.rand(5, 20, 24, generator=g, dtype=torch.float64), torch.rand(5, 20, 24, generator=g, dtype=torch.float64)
    batch = ssim_map(a, b)
    for i in range(5):
        torch.testing.assert_close(batch[i], ssim_map(a[i], b[i]), rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="one shape"):
        ssim_map(a, b[0])
    assert ssim_map(a[:0], b[:0]).shape == (0, 20, 24)
