"""The view prior: an untrained prior is the built-in generator, training lowers its error, the weights round-trip,
hard inputs stay bounded, the shipped weights are what they say, and the workflow trains and uses them."""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from tests.test_workflow import checkout, planned, snakemake
from wildsmoke.io.h5 import read_attrs
from wildsmoke.suite.synthetic import look_at
from wildsmoke.views.prior_data import PriorDataConfig, builtin_views, make_samples, random_camera
from wildsmoke.views.prior_model import (
    PriorModelConfig,
    ViewPrior,
    apply_prior,
    load_prior,
    mean_squared_errors,
    pitch_and_focal,
    prior_views,
    save_prior,
    train_prior,
    training_set,
)
from wildsmoke.views.schedule import Views

SHIPPED = Path(__file__).resolve().parent.parent / "wildsmoke" / "views" / "weights"
TINY_DATA = PriorDataConfig(plumes=3, frames=6, samples_per_plume=2, size=32, offsets=(-20.0, 20.0), seed=5)
TINY_MODEL = PriorModelConfig(width=4, steps=40, batch=4, crop=16, learning_rate=3e-3, held_out_plumes=1, validate_every=20)


@pytest.fixture(scope="module")
def data():
    samples = make_samples(TINY_DATA)
    return training_set(samples, *builtin_views(samples))


def test_an_untrained_prior_is_the_builtin_generator():
    rng = np.random.default_rng(0)
    base_smoke, base_alpha = rng.uniform(0, 1, (2, 2, 3, 20, 28)).astype(np.float32)  # sides not multiples of 8
    smoke, alpha = rng.uniform(0, 1, (2, 2, 20, 28)).astype(np.float32)
    out_smoke, out_alpha = apply_prior(
        ViewPrior(4), base_smoke, base_alpha, smoke, alpha, np.array([-10.0, 10.0, 20.0]), np.array([5.0, 20.0]), np.ones(2)
    )
    assert np.array_equal(out_smoke, base_smoke) and np.array_equal(out_alpha, base_alpha)


def test_training_lowers_the_error_below_the_builtin_on_the_plumes_it_saw(data):
    model, curves, held_out = train_prior(data, TINY_MODEL)
    seen = data.subset(data.plume < 2)
    errors = np.array(list(mean_squared_errors(model, seen).values()))
    assert errors[:, :2].sum() < errors[:, 2:].sum()  # prior radiance + opacity MSE below the built-in's
    assert curves["loss"].shape == (TINY_MODEL.steps,) and np.isfinite(curves["loss"]).all()
    assert curves["validation_step"].tolist() == [20, 40] and curves["validation_mse"].shape == (2, 2)
    assert held_out == mean_squared_errors(model, data.subset(data.plume == 2))  # the last validation, plume 2 held out


def test_weights_round_trip_and_a_bad_file_names_itself(tmp_path, data):
    torch.manual_seed(1)
    model = ViewPrior(4)
    torch.nn.init.normal_(model.head.weight, std=0.1)  # not the identity, so the outputs say whether the weights came back
    path = tmp_path / "prior.pt"
    save_prior(path, model, dataclasses.replace(TINY_MODEL, width=4), {"stage": "prior_model"})
    loaded, provenance = load_prior(path)
    args = (data.base[:3, 0], data.base[:3, 1], data.frame[:3, 0], data.frame[:3, 1])
    views = [
        apply_prior(m, args[0][None], args[1][None], args[2][:1], args[3][:1], np.zeros(3), np.zeros(1), np.ones(1))
        for m in (model, loaded)
    ]
    assert provenance == {"stage": "prior_model"} and np.array_equal(views[0][0], views[1][0])
    (tmp_path / "bad.pt").write_bytes(b"not torch")
    with pytest.raises(ValueError, match="bad.pt"):
        load_prior(tmp_path / "bad.pt")


def test_pitch_and_focal_are_the_cameras_drawn():
    rng = np.random.default_rng(2)
    drawn = [random_camera(rng, 64, np.zeros(3)) for _ in range(20)]
    pitch, focal = pitch_and_focal(np.stack([c[0] for c in drawn]), np.stack([c[1] for c in drawn]), 64)
    # the look-at point is jittered about the pivot by up to 0.08 of a 1.6-2.8 radius: within about 3 deg
    assert np.abs(pitch - [c[2] for c in drawn]).max() < 4.0 and np.allclose(focal, [c[3] for c in drawn])
    level = look_at(np.array([0.0, 0.0, 2.0]), np.zeros(3))
    assert abs(pitch_and_focal(level[None], np.eye(3)[None], 1)[0][0]) < 1e-9


@pytest.mark.parametrize("case", ["empty", "opaque", "tiny"])
def test_hard_inputs_give_bounded_views(case):
    torch.manual_seed(0)
    model = ViewPrior(4)
    torch.nn.init.normal_(model.head.weight, std=1.0)  # a far-from-trained prior: large residuals
    side = 3 if case == "tiny" else 16
    fill = {"empty": 0.0, "opaque": 1.0, "tiny": 0.5}[case]
    images = np.full((2, 2, side, side), fill, np.float32)
    c2w = np.stack([look_at(np.array([0.0, 1.0, 2.0]), np.zeros(3))] * 2)
    base = Views(images=images, alpha=images.copy(), c2w=np.zeros((2, 2, 4, 4)), offsets=np.array([-30.0, 30.0]))
    views = prior_views(model, base, images[:, 0], images[:, 0], c2w, np.diag([side * 1.3, side * 1.3, 1.0]))
    for image in (views.images, views.alpha):
        assert image.shape == images.shape and np.isfinite(image).all() and image.min() >= 0 and image.max() <= 1


def test_the_shipped_weights_are_small_and_say_where_they_came_from():
    path = SHIPPED / "view_prior.pt"
    assert path.stat().st_size <= 20 * 2**20
    model, provenance = load_prior(path)
    assert sum(p.numel() for p in model.parameters()) <= 5_000_000
    assert provenance["stage"] == "prior_model" and provenance["inputs"]["data"]["sha256"]
    summary = json.loads((SHIPPED / "view_prior.json").read_text())["summary"]
    assert summary == provenance["summary"] and (SHIPPED / "view_prior_loss.png").stat().st_size > 0


def test_rule_prior_model_trains_on_the_prior_data_and_reruns_nothing(tmp_path):
    root = checkout(tmp_path)
    (root / "tiny.yaml").write_text(
        "prior: {plumes: 2, frames: 5, samples_per_plume: 1, size: 16, offsets: [-10, 10]}\n"
        "prior_model: {width: 4, steps: 3, batch: 2, crop: 8, held_out_plumes: 1, validate_every: 3}\n"
    )
    configs = ("config.yaml", "tiny.yaml")
    snakemake(root, "results/prior/view_prior.pt", configs=configs)
    model, provenance = load_prior(root / "results/prior/view_prior.pt")
    data_digest = read_attrs(root / "results/prior/prior_data.h5")  # the dataset the weights name is the one made
    assert provenance["inputs"]["data"]["path"] == "results/prior/prior_data.h5" and data_digest["provenance"]
    scores = json.loads((root / "results/prior/view_prior.json").read_text())
    assert len(scores["curves"]["loss"]) == 3 and set(scores["summary"]["held_out_psnr_db"]) == {"-10", "10"}
    assert (root / "results/prior/view_prior_loss.png").stat().st_size > 0
    assert planned(snakemake(root, "results/prior/view_prior.pt", "-n", configs=configs)) == {}
