import numpy as np

from wildsmoke.extract import dense_smoke, light_smoke

RNG = np.random.default_rng(0)


def _scene(shape=(2, 16, 16)):
    background = RNG.uniform(0.0, 0.6, shape + (3,)).astype(np.float32)
    alpha = RNG.uniform(0.0, 0.9, shape).astype(np.float32)
    light = np.array([0.9, 0.88, 0.85], np.float32)
    frames = background * (1 - alpha[..., None]) + light * alpha[..., None]
    return frames, background, alpha, light


def test_light_smoke_inverts_the_haze_model():
    frames, background, alpha, light = _scene()
    radiance, opacity = light_smoke(frames, background, light, np.ones_like(alpha))
    # only where the background contrasts with A is S measurable; CONTRAST_FLOOR biases by < 5% there
    contrast = ((background - light) ** 2).sum(-1)
    measurable = contrast > 0.05
    np.testing.assert_allclose(opacity[measurable], alpha[measurable], atol=0.05)
    np.testing.assert_allclose(radiance, opacity * light.mean(), atol=0.01)


def test_light_smoke_is_zero_outside_the_masks():
    frames, background, alpha, light = _scene()
    _, opacity = light_smoke(frames, background, light, np.zeros_like(alpha))
    assert np.all(opacity == 0)


def test_light_smoke_hard_cases_finite_and_in_range():
    shape = (3, 8, 8)
    light = np.array([0.9, 0.9, 0.9], np.float32)
    cases = {
        "background equals A": (np.broadcast_to(light, shape + (3,)), np.broadcast_to(light, shape + (3,))),
        "saturated": (np.ones(shape + (3,), np.float32), np.ones(shape + (3,), np.float32) * 0.2),
        "black": (np.zeros(shape + (3,), np.float32), np.zeros(shape + (3,), np.float32)),
    }
    for name, (frames, background) in cases.items():
        radiance, opacity = light_smoke(frames, background, light, np.ones(shape, np.float32))
        for array in (radiance, opacity):
            assert np.isfinite(array).all(), name
            assert array.min() >= 0 and array.max() <= 1, name
    frames, background = cases["background equals A"]
    _, opacity = light_smoke(frames, background, light, np.ones(shape, np.float32))
    assert opacity.max() == 0  # no contrast: no measurable smoke


def test_dense_smoke_masks_the_grey_frame():
    frames = np.full((1, 4, 4, 3), 0.5, np.float32)
    masks = np.zeros((1, 4, 4), np.float32)
    masks[0, 1:3, 1:3] = 1.0
    radiance, opacity = dense_smoke(frames, masks)
    np.testing.assert_allclose(radiance, 0.5 * masks, atol=1e-6)
    np.testing.assert_array_equal(opacity, masks)
