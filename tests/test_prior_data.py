"""Training pairs for the view prior: seeded, well-formed, the views the cameras say, and a workflow target."""

import dataclasses

import numpy as np
import pytest

from tests.test_workflow import checkout, planned, snakemake
from wildsmoke.io.h5 import read_attrs, read_h5
from wildsmoke.suite.synthetic import SceneSpec, simulate_density
from wildsmoke.views.prior_data import SMOKE_POINTS, PriorDataConfig, builtin_views, make_samples

TINY = PriorDataConfig(plumes=2, frames=6, samples_per_plume=2, size=24, offsets=(-20.0, 0.0, 25.0), seed=3)


@pytest.fixture(scope="module")
def samples():
    return make_samples(TINY)


def test_shapes_ranges_and_no_nan(samples):
    n, v, s = TINY.plumes * TINY.samples_per_plume, len(TINY.offsets), TINY.size
    assert samples.input_smoke.shape == samples.input_alpha.shape == (n, 3, s, s)
    assert samples.view_smoke.shape == samples.view_alpha.shape == (n, v, s, s)
    assert samples.c2w.shape == (n, 4, 4) and samples.k.shape == (n, 3, 3) and np.array_equal(samples.offsets, TINY.offsets)
    for image in (samples.input_smoke, samples.input_alpha, samples.view_smoke, samples.view_alpha):
        assert np.isfinite(image).all() and image.min() >= 0 and image.max() <= 1
    assert samples.pivot.shape == (n, 3) and samples.points.shape == samples.frame_points.shape == (n, SMOKE_POINTS, 3)
    assert np.allclose(samples.points.mean(1), samples.pivot, atol=0.15)  # drawn by density about its centroid
    assert np.array_equal(samples.plume, [0, 0, 1, 1]) and ((samples.frame >= 1) & (samples.frame <= TINY.frames - 2)).all()
    assert (samples.input_alpha[:, 1].reshape(n, -1).max(1) > 0.05).all()  # every sample sees smoke


def test_the_view_at_offset_zero_is_the_input_frame_and_others_differ(samples):
    at_zero = list(TINY.offsets).index(0.0)
    assert np.array_equal(samples.view_smoke[:, at_zero], samples.input_smoke[:, 1])
    assert np.array_equal(samples.view_alpha[:, at_zero], samples.input_alpha[:, 1])
    turned = samples.view_alpha[:, 2].astype(np.float64) - samples.input_alpha[:, 1]
    assert np.abs(turned).mean() > 1e-3  # 25 deg around the plume: another silhouette


def test_neighbouring_frames_are_close_but_not_equal(samples):
    step = np.abs(samples.input_alpha[:, 2].astype(np.float64) - samples.input_alpha[:, 1]).mean()
    assert 0 < step < 0.5 * samples.input_alpha[:, 1].astype(np.float64).mean()


def test_the_builtin_baseline_gives_bounded_views_of_every_sample(samples):
    smoke, alpha = builtin_views(samples)
    assert smoke.shape == alpha.shape == samples.view_smoke.shape
    assert np.isfinite(smoke).all() and smoke.min() >= 0 and alpha.max() <= 1
    at_zero = list(TINY.offsets).index(0.0)
    error = np.abs(alpha[:, at_zero] - samples.input_alpha[:, 1].astype(np.float32)).mean()
    assert error < 0.05  # offset 0 lifts the frame back onto itself, up to its depth blur


def test_seeded(samples):
    again = make_samples(TINY)
    assert all(np.array_equal(getattr(samples, f.name), getattr(again, f.name)) for f in dataclasses.fields(samples))
    other = make_samples(dataclasses.replace(TINY, seed=4))
    assert not np.array_equal(other.input_smoke, samples.input_smoke)


def test_bad_settings_name_the_setting():
    with pytest.raises(ValueError, match="plumes"):
        PriorDataConfig(plumes=0)
    with pytest.raises(ValueError, match="buoyancy"):
        SceneSpec(buoyancy=-0.1)


def test_buoyancy_is_the_plumes_own():
    still, rising = (simulate_density(SceneSpec(frames=6, buoyancy=b), np.random.default_rng(0)) for b in (0.0, 0.3))
    height = np.arange(still.shape[2])
    centre = [float((d[-1].sum(axis=(0, 2)) * height).sum() / d[-1].sum()) for d in (still, rising)]
    assert centre[1] > centre[0]  # the buoyant plume's mass sits higher


def test_rule_prior_data_writes_the_dataset_with_provenance_and_reruns_nothing(tmp_path):
    root = checkout(tmp_path)
    (root / "tiny.yaml").write_text("prior: {plumes: 1, frames: 5, samples_per_plume: 1, size: 16, offsets: [-10, 10]}\n")
    configs = ("config.yaml", "tiny.yaml")
    snakemake(root, "results/prior/prior_data.h5", configs=configs)
    smoke, offsets = read_h5(root / "results/prior/prior_data.h5", "view_smoke", "offsets")
    assert smoke.shape == (1, 2, 16, 16) and offsets.tolist() == [-10.0, 10.0]
    assert read_attrs(root / "results/prior/prior_data.h5")["provenance"]["stage"] == "prior_data"
    assert (root / "results/prior/prior_data.png").stat().st_size > 0
    assert planned(snakemake(root, "results/prior/prior_data.h5", "-n", configs=configs)) == {}
