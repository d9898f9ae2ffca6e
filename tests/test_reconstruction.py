"""The particle stages alone on dev_light, from ground-truth smoke, cameras and points (slow).

Isolates the 3D reconstruction from the extraction and camera stages: the smoke the particles
fit is the ground truth's, so the scores say what physical + visual particles (with built-in
views from that smoke) make of a perfect extraction. Thresholds sit below this machine's run
(bench figures in the closing notes) so that a regression of a few dB fails.
"""

import numpy as np
import pytest

from tests.conftest import SHARED_DATA
from wildsmoke.asset.evaluation import gt_scores, render_predictions
from wildsmoke.particles.gaussians import Supervision, Switches
from wildsmoke.particles.pbf.solver import PBFConfig
from wildsmoke.particles.physical import PhysicalConfig, train_physical
from wildsmoke.particles.visual import VisualConfig, train_visual
from wildsmoke.views.lift import builtin
from wildsmoke.views.schedule import ViewsConfig, frame_weights

TRAIN, TOTAL = 56, 64


@pytest.mark.slow
def test_particles_from_ground_truth_smoke_on_dev_light():
    path = SHARED_DATA / "dev_light" / "gt.npz"
    assert path.exists(), f"{path}: the synthetic development scene is needed for this measurement"
    gt = dict(np.load(path))
    smoke, alpha = gt["smoke_input"][:TOTAL].astype(np.float32), gt["alpha_input"][:TOTAL].astype(np.float32)
    c2w = gt["c2w"][:TOTAL].astype(np.float32)
    K = np.repeat(gt["K"][None].astype(np.float32), TOTAL, axis=0)
    rng = np.random.default_rng(0)
    density = gt["density"][0]
    cells = np.argwhere(density > 0.01 * density.max())
    points = (
        gt["grid_lo"] + (cells[rng.choice(len(cells), 200, replace=False)] + rng.random((200, 3))) * float(gt["voxel"])
    ).astype(np.float32)
    config = ViewsConfig()
    views = builtin(smoke[:TRAIN], alpha[:TRAIN], c2w[:TRAIN], gt["K"], points, config)
    weights = np.repeat(
        frame_weights(TRAIN, config.clip_length, config.decay, config.min_weight)[:, None], len(config.offsets), axis=1
    )
    sup = Supervision(
        images=smoke[:TRAIN],
        alphas=alpha[:TRAIN],
        c2w=c2w[:TRAIN],
        K=K[:TRAIN],
        view_images=views.images,
        view_alphas=views.alpha,
        view_c2w=views.c2w.astype(np.float32),
        view_weights=weights.astype(np.float32),
    )
    physical = train_physical(sup, points, 24.0, PhysicalConfig(), PBFConfig(), Switches(), TOTAL)
    visual = train_visual(sup, points, physical.positions, physical.kernel_radius, VisualConfig(), Switches(), TOTAL)
    h, w = smoke.shape[1:]
    predictions = render_predictions(visual.frames, c2w, K, w, h)
    scores = gt_scores(predictions, smoke, gt["smoke_novel"][:TOTAL].astype(np.float32), TRAIN)
    assert np.isfinite(np.concatenate([predictions["input_view"], predictions["novel_view"]])).all()
    # measured 2026-12-12 (2 cores): 42.64, 25.40, 23.24, 17.47 dB (black 15.6-16.2)
    floors = {"reconstruction": 38.0, "novel_view": 23.0, "future_input_view": 21.0, "future_novel_view": 16.8}
    for key, floor in floors.items():
        assert scores[key]["psnr"] > floor, (key, scores[key])
