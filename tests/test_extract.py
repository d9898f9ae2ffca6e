import itertools

import numpy as np
import pytest

from wildsmoke.clean.extract import fit_smoke_grey, light_smoke, masked_smoke
from wildsmoke.core.imaging import to_gray

RNG = np.random.default_rng(0)


def _scene(shape=(2, 16, 16), shading=0.0):
    """Frames of grey smoke over a random background: ``I = B (1 - S) + c S``, ``c = 0.9 (1 + shading u)``."""
    background = RNG.uniform(0.0, 0.6, shape + (3,)).astype(np.float32)
    alpha = RNG.uniform(0.0, 0.9, shape).astype(np.float32)
    light = np.array([0.92, 0.9, 0.88], np.float32)  # its grey, the mean, is 0.9
    grey = 0.9 * (1.0 + shading * RNG.uniform(-1.0, 1.0, shape)).astype(np.float32)
    frames = background * (1 - alpha[..., None]) + (grey * alpha)[..., None]
    return frames, background, alpha, light, grey


def test_light_smoke_inverts_the_haze_model():
    frames, background, alpha, light, grey = _scene()
    radiance, opacity = light_smoke(
        frames, background, float(light.mean()), np.ones_like(alpha), colour_prior=1.0, window_sigma_px=0.0
    )
    # only where the background contrasts with the smoke's grey is S measurable; the ridge biases by < 5% there
    contrast = ((background - 0.9) ** 2).sum(-1)
    measurable = contrast > 0.05
    np.testing.assert_allclose(opacity[measurable], alpha[measurable], atol=0.05)
    np.testing.assert_allclose(radiance[measurable], (grey * alpha)[measurable], atol=0.05)


def test_light_smoke_colour_prior_lets_the_smoke_grey_stray_from_a():
    frames, background, alpha, light, grey = _scene(shading=0.3)
    errors = {}
    for prior in (0.3, 1000.0):
        _, opacity = light_smoke(
            frames, background, float(light.mean()), np.ones_like(alpha), colour_prior=prior, window_sigma_px=0.0
        )
        errors[prior] = np.abs(opacity - alpha).mean()
    assert errors[0.3] < 0.8 * errors[1000.0]  # shaded smoke: a fixed colour misreads S (measured 0.71x)
    radiance, opacity = light_smoke(
        frames, background, float(light.mean()), np.ones_like(alpha), colour_prior=1000.0, window_sigma_px=0.0
    )
    unclipped = opacity < 0.9
    np.testing.assert_allclose(radiance[unclipped], 0.9 * opacity[unclipped], atol=0.01)  # the paper's radiance A S


def test_light_smoke_rejects_a_negative_colour_prior():
    frames, background, alpha, light, _ = _scene()
    with pytest.raises(ValueError, match="colour_prior"):
        light_smoke(frames, background, float(light.mean()), np.ones_like(alpha), colour_prior=-1.0, window_sigma_px=0.0)


def test_light_smoke_is_zero_outside_the_masks():
    frames, background, alpha, light, _ = _scene()
    radiance, opacity = light_smoke(
        frames, background, float(light.mean()), np.zeros_like(alpha), colour_prior=1.0, window_sigma_px=0.0
    )
    assert np.all(opacity == 0) and np.all(radiance == 0)


def test_light_smoke_hard_cases_finite_and_in_range():
    shape = (3, 8, 8)
    light = np.array([0.9, 0.9, 0.9], np.float32)
    cases = {
        "background equals A": (np.broadcast_to(light, shape + (3,)), np.broadcast_to(light, shape + (3,))),
        "saturated": (np.ones(shape + (3,), np.float32), np.ones(shape + (3,), np.float32) * 0.2),
        "black": (np.zeros(shape + (3,), np.float32), np.zeros(shape + (3,), np.float32)),
    }
    for (name, (frames, background)), sigma in itertools.product(cases.items(), (0.0, 1.0)):
        radiance, opacity = light_smoke(
            frames, background, float(light.mean()), np.ones(shape, np.float32), colour_prior=1.0, window_sigma_px=sigma
        )
        for array in (radiance, opacity):
            assert np.isfinite(array).all(), name
            assert array.min() >= 0 and array.max() <= 1, name
    frames, background = cases["background equals A"]
    _, opacity = light_smoke(
        frames, background, float(light.mean()), np.ones(shape, np.float32), colour_prior=1.0, window_sigma_px=0.0
    )
    assert opacity.max() == 0  # no contrast: no measurable smoke


def test_dense_smoke_fitted_as_haze_leaves_out_the_background_that_the_masked_frame_counts():
    """Dense smoke's thin edges: the haze fit's opacity and radiance against the masked frame's (the paper's)."""
    frames, background, alpha, light, grey = _scene()
    masks = np.zeros(alpha.shape, np.float32)
    masks[:, 2:14, 2:14] = 1.0
    inside = masks > 0
    truth = grey * alpha * masks
    radiance, opacity = light_smoke(frames, background, float(light.mean()), masks, colour_prior=1.0, window_sigma_px=0.0)
    assert np.abs(opacity[inside] - alpha[inside]).max() < 0.05  # the mask would say 1 there
    assert opacity[~inside].max() == 0 and radiance[~inside].max() == 0
    masked, _ = masked_smoke(frames, masks)
    np.testing.assert_allclose(masked, masks * to_gray(frames), atol=1e-6)  # the paper's f_g(M) * grey(I)
    # the masked frame counts the background seen through the smoke as smoke; the haze fit does not
    assert np.abs(radiance - truth)[inside].mean() < 0.05 * np.abs(masked - truth)[inside].mean()  # measured 0.006x
    for array in (radiance, opacity):
        assert np.isfinite(array).all() and array.min() >= 0 and array.max() <= 1


def test_masked_smoke_is_the_masked_grey_frame_with_the_mask_as_opacity():
    frames = np.full((1, 4, 4, 3), 0.5, np.float32)
    masks = np.zeros((1, 4, 4), np.float32)
    masks[0, 1:3, 1:3] = 1.0
    radiance, opacity = masked_smoke(frames, masks)
    np.testing.assert_allclose(radiance, 0.5 * masks, atol=1e-6)
    np.testing.assert_array_equal(opacity, masks)


def test_light_smoke_window_averages_out_the_video_noise():
    rng = np.random.default_rng(3)
    shape = (2, 32, 32)
    yy, xx = np.mgrid[0:32, 0:32]
    alpha = np.broadcast_to(0.5 * np.exp(-((yy - 16) ** 2 + (xx - 16) ** 2) / 80.0), shape).astype(np.float32)
    background = rng.uniform(0.0, 0.5, shape + (3,)).astype(np.float32)
    frames = background * (1 - alpha[..., None]) + 0.9 * alpha[..., None] + rng.normal(0, 0.02, shape + (3,))
    light = np.full(3, 0.9, np.float32)
    errors = {}
    for sigma in (0.0, 1.0):
        radiance, opacity = light_smoke(
            frames.astype(np.float32), background, float(light.mean()), np.ones(shape, np.float32), 1.0, sigma
        )
        assert np.isfinite(opacity).all() and np.isfinite(radiance).all()
        errors[sigma] = np.sqrt(((opacity - alpha) ** 2).mean())
    assert errors[1.0] < 0.75 * errors[0.0]
    with pytest.raises(ValueError, match="window_sigma_px"):
        light_smoke(frames.astype(np.float32), background, float(light.mean()), np.ones(shape, np.float32), 1.0, -1.0)


def test_fit_smoke_grey_finds_the_video_s_smoke_darker_than_a():
    rng = np.random.default_rng(5)
    shape = (3, 24, 24)
    background = rng.uniform(0.0, 0.8, shape + (3,)).astype(np.float32)  # colours spread: S and m separable
    alpha = rng.uniform(0.1, 0.8, shape).astype(np.float32)
    frames = background * (1 - alpha[..., None]) + (0.7 * alpha)[..., None]
    masks = np.ones(shape, np.float32)
    grey = fit_smoke_grey(frames, background, masks, window_sigma_px=0.0)
    assert grey is not None and abs(grey - 0.7) < 0.03
    # with it, the inversion beats the (brighter) atmospheric light's grey
    errors = [np.abs(light_smoke(frames, background, a, masks, 1.0, 0.0)[1] - alpha).mean() for a in (grey, 0.9)]
    assert errors[0] < 0.5 * errors[1]


@pytest.mark.parametrize("case", ["grey background", "no smoke"])
def test_fit_smoke_grey_gives_none_when_it_cannot_tell(case):
    shape = (2, 16, 16)
    background = np.full(shape + (3,), 0.3, np.float32)  # one grey everywhere: S and m not separable
    frames = background * 0.5 + 0.4
    masks = np.ones(shape, np.float32) if case == "grey background" else np.zeros(shape, np.float32)
    assert fit_smoke_grey(frames, background, masks, window_sigma_px=1.0) is None
