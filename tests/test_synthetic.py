"""The synthetic scene generator (wildsmoke/suite/synthetic.py): the scenes' formats, geometry, seeding, kinds."""

import os
import subprocess
import sys

import cv2
import numpy as np
import pytest

from tests.conftest import REPO
from wildsmoke.core.geometry import F_FLIP
from wildsmoke.io.dust3r import read_dust3r
from wildsmoke.io.gt import GT_SHAPES, read_gt
from wildsmoke.suite import synthetic as S

FRAMES, SIZE = 8, 48
PREROLL = -10  # a short pre-roll keeps the tiny scenes fast (the suite's default is 30 frames)
# float16 points (|x| < 6 world units: 3e-3 rounding) seen from about 2 units at focal 60 px: < 0.1 px
REPROJECTION_PX = 0.25


def tiny(**changes) -> S.SceneSpec:
    return S.SceneSpec(**{"frames": FRAMES, "size": SIZE, "seed": 7, "source_start": PREROLL, **changes})


@pytest.fixture(scope="module")
def scene() -> S.Scene:
    return S.synthesize(tiny(background="moving", camera="orbit"))


def test_every_array_has_the_provided_scenes_shape_and_dtype(scene, tmp_path):
    t, h, w = FRAMES, SIZE, SIZE
    gt_expected = {
        "video": ((t, h, w, 3), np.uint8),
        "background": ((t, h, w, 3), np.uint8),
        **{n: ((t, h, w), np.float16) for n in ("smoke_input", "alpha_input", "smoke_novel", "alpha_novel")},
        "K": ((3, 3), np.float64),
        "c2w": ((t, 4, 4), np.float64),
        "density": ((t,) + S.GRID_SHAPE, np.float16),
        "grid_lo": ((3,), np.float64),
        "voxel": ((), np.float64),
        "sigma_scale": ((), np.float64),
    }
    dust3r_expected = {
        "poses": ((t, 4, 4), np.float32),
        "focals": ((t,), np.float32),
        "pp": ((t, 2), np.float32),
        "pts3d": ((t, h, w, 3), np.float16),
        "conf": ((t, h, w), np.float16),
    }
    for arrays, expected in ((scene.gt, gt_expected), (scene.dust3r, dust3r_expected)):
        assert set(arrays) == set(expected)
        for name, (shape, dtype) in expected.items():
            assert arrays[name].shape == shape and arrays[name].dtype == dtype, name
    np.savez(tmp_path / "gt.npz", **scene.gt)
    np.savez(tmp_path / "dust3r.npz", **scene.dust3r)
    read_gt(tmp_path / "gt.npz", tuple(GT_SHAPES), FRAMES)  # the project's own checks
    read_dust3r(tmp_path / "dust3r.npz", FRAMES)
    assert scene.dust3r["conf"].min() >= 1.0  # DUSt3R's confidences are >= 1


def test_opacity_in_unit_range_without_nan(scene):
    for name in ("smoke_input", "alpha_input", "smoke_novel", "alpha_novel", "density"):
        a = scene.gt[name].astype(np.float32)
        assert np.isfinite(a).all(), name
        assert a.min() >= 0.0 and (a.max() <= 1.0 or name == "density"), name
    assert scene.gt["alpha_input"].max() > 0.3  # there is smoke to see
    assert np.isfinite(scene.dust3r["pts3d"].astype(np.float32)).all()


def test_composite_is_the_video_frame_within_rounding(scene):
    gt = scene.gt
    smoke, alpha = gt["smoke_input"].astype(np.float32)[..., None], gt["alpha_input"].astype(np.float32)[..., None]
    composite = (smoke + (1.0 - alpha) * gt["background"] / 255.0) * 255.0
    assert np.abs(composite - gt["video"]).max() <= 0.5 + 1e-3
    assert np.abs(gt["video"].astype(int) - gt["background"]).max() > 20  # the smoke shows


def test_pointmaps_project_back_to_their_own_pixel(scene):
    gt, d = scene.gt, scene.dust3r
    first_cv = gt["c2w"][0] @ F_FLIP
    world = d["pts3d"].astype(np.float64) / S.DUST3R_SCALE @ first_cv[:3, :3].T + first_cv[:3, 3]
    j, i = np.meshgrid(np.arange(SIZE) + 0.5, np.arange(SIZE) + 0.5)
    k = gt["K"]
    for t in range(FRAMES):
        w2c = np.linalg.inv(gt["c2w"][t])
        cam = world[t] @ w2c[:3, :3].T + w2c[:3, 3]
        assert (cam[..., 2] < 0).all()  # in front of the OpenGL camera
        u = k[0, 0] * cam[..., 0] / -cam[..., 2] + k[0, 2]
        v = k[1, 2] - k[1, 1] * cam[..., 1] / -cam[..., 2]
        assert np.abs(u - j).max() < REPROJECTION_PX and np.abs(v - i).max() < REPROJECTION_PX
        # DUSt3R's pose of frame t, back in our world, is frame t's camera
        pose = d["poses"][t].astype(np.float64)
        pose[:3, 3] /= S.DUST3R_SCALE
        np.testing.assert_allclose(first_cv @ pose @ F_FLIP, gt["c2w"][t], atol=1e-5)
    smoke = gt["alpha_input"] > S.SURFACE_ALPHA
    assert smoke.any()
    hi = S.GRID_LO + np.array(S.GRID_SHAPE) * S.VOXEL
    inside = np.all((world[smoke] > S.GRID_LO - S.VOXEL) & (world[smoke] < hi + S.VOXEL), axis=1)
    assert inside.all()  # smoke pixels show points on the smoke, in its grid
    assert np.linalg.norm(world[~smoke][:, [0, 2]], axis=1).max() > 3.0  # the others include the far set


def test_reference_mask_is_frame_zero_opacity_above_threshold(scene):
    np.testing.assert_array_equal(scene.reference_mask, scene.gt["alpha_input"][0] > 0.03)
    assert 0 < scene.reference_mask.sum() < SIZE * SIZE


def test_same_seed_same_arrays_other_seed_differs(scene):
    again = S.synthesize(tiny(background="moving", camera="orbit"))
    for name in scene.gt:
        np.testing.assert_array_equal(again.gt[name], scene.gt[name], err_msg=name)
    for name in scene.dust3r:
        np.testing.assert_array_equal(again.dust3r[name], scene.dust3r[name], err_msg=name)
    other = S.synthesize(tiny(background="moving", camera="orbit", seed=8))
    assert not np.array_equal(other.gt["density"], scene.gt["density"])
    assert not np.array_equal(other.gt["background"], scene.gt["background"])


@pytest.mark.parametrize("camera", S.CAMERAS)
def test_camera_paths(camera):
    spec = tiny(camera=camera, pitch_deg=(5.0, 25.0), radius=(2.4, 1.8))
    c2w = S.camera_path(spec, np.random.default_rng(0))
    np.testing.assert_allclose(
        c2w[:, :3, :3] @ c2w[:, :3, :3].transpose(0, 2, 1), np.broadcast_to(np.eye(3), (FRAMES, 3, 3)), atol=1e-9
    )  # rotations
    moved = np.abs(c2w - c2w[0]).max()
    if camera == "static":
        assert moved == 0.0
    else:
        assert moved > 1e-3
    centres = c2w[:, :3, 3] - [0.0, spec.target_height, 0.0]
    if camera == "dolly":
        np.testing.assert_allclose(np.linalg.norm(centres, axis=1), np.linspace(2.4, 1.8, FRAMES))
    if camera == "rising":
        assert np.all(np.diff(centres[:, 1]) > 0)


def test_smoke_absent_at_first_has_no_opacity_before_the_source_starts():
    start = 4
    late = S.synthesize(tiny(source_start=start, size=32))
    alpha = late.gt["alpha_input"].astype(np.float32)
    assert alpha[:start].max() == 0.0 and late.gt["density"][:start].max() == 0.0
    assert alpha[-1].max() > 0.05
    assert not late.reference_mask.any()  # frame 0 shows no smoke: a later reference frame is needed
    annotated = S.synthesize(tiny(source_start=start, size=32, reference_frame=FRAMES - 1))
    np.testing.assert_array_equal(annotated.reference_mask, alpha[-1] > S.REFERENCE_ALPHA)
    assert annotated.reference_mask.any()
    with pytest.raises(ValueError, match=r"SceneSpec\.reference_frame = 8 is out of range"):
        tiny(reference_frame=FRAMES)


def _blobs(density: np.ndarray) -> int:
    """8-connected blobs of the density's side projection (sum over x: as the default cameras see it) above a
    tenth of its maximum, in a band above the sources (at the floor the two sources' spread joins them)."""
    front = density.sum(axis=0)[S.GRID_SHAPE[1] // 6 : S.GRID_SHAPE[1] // 2]
    _, labels = cv2.connectedComponents((front > 0.1 * front.max()).astype(np.uint8), connectivity=8)
    return int(labels.max())


@pytest.mark.parametrize("plumes", [1, 2])
def test_plumes_make_as_many_blobs(plumes):
    density = S.simulate_density(tiny(plumes=plumes), np.random.default_rng(0))
    assert _blobs(density[-1]) == plumes


def test_suite_extraction_target_plans():
    """A dry run of the suite's light target: the config merges and validates, every suite scene plans."""
    env = {**os.environ, "PYTHONPATH": str(REPO), "TI_SKIP_VERSION_CHECK": "ON"}
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "snakemake",
            "-n",
            "--cores",
            "1",
            "--nolock",
            "results/suite/extraction.md",
            "--configfile",
            "config.yaml",
            "bench/suite.yaml",
        ],
        cwd=REPO,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr[-2000:] + result.stdout[-2000:]
    assert "suite_extraction_report" in result.stdout and "synthesize" in result.stdout
