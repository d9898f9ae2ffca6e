"""COLMAP's structure from motion (wildsmoke.cameras.colmap) on a set it can see: a textured
ground plane inside a textured cylinder, filmed along an orbit by known cameras."""

import sys
from dataclasses import replace
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from tests.test_cameras import look_at_gl
from wildsmoke.cameras import colmap
from wildsmoke.cameras.colmap import CONSENSUS_SHARE, _consensus, _mapping_process, background_masks, reconstruct
from wildsmoke.cameras.model import CameraConfig
from wildsmoke.core.geometry import camera_rays_gl, opencv_to_opengl, pixel_centres, rotation_angle_deg

SIZE = 96
FOCAL_PX = 1.1 * SIZE
CYLINDER_RADIUS = 5.0
TEXTURE_PX_PER_UNIT = 60.0


def texture(seed: int) -> np.ndarray:
    """(1024, 1024) float32 in [0, 1]: blurred noise at two scales (corners for SIFT)."""
    rng = np.random.default_rng(seed)
    fine = cv2.GaussianBlur(rng.random((1024, 1024)).astype(np.float32), (0, 0), 1.5)
    coarse = cv2.resize(rng.random((64, 64)).astype(np.float32), (1024, 1024), interpolation=cv2.INTER_CUBIC)
    image = 0.6 * fine / fine.max() + 0.4 * np.clip(coarse, 0, 1)
    return (image - image.min()) / (image.max() - image.min())


def render_set(c2w: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Frames (T,SIZE,SIZE,3) of the ground y = 0 (inside the cylinder) and the cylinder of radius
    CYLINDER_RADIUS about the y axis, each textured by world position, from OpenGL cameras."""
    ground, wall = texture(1), texture(2)
    uv = pixel_centres(SIZE, SIZE)
    frames = []
    for cam in c2w:
        o, d = cam[:3, 3], camera_rays_gl(cam, k, uv)
        a = d[:, 0] ** 2 + d[:, 2] ** 2
        b = o[0] * d[:, 0] + o[2] * d[:, 2]
        c = o[0] ** 2 + o[2] ** 2 - CYLINDER_RADIUS**2
        t_wall = (-b + np.sqrt(b**2 - a * c)) / a  # the camera is inside: the far root
        t_ground = np.where(d[:, 1] < -1e-6, -o[1] / np.minimum(d[:, 1], -1e-6), np.inf)
        on_ground = t_ground < t_wall
        p = o + np.where(on_ground, t_ground, t_wall)[:, None] * d
        gx, gy = (p[:, 0] + 8) * TEXTURE_PX_PER_UNIT % 1024, (p[:, 2] + 8) * TEXTURE_PX_PER_UNIT % 1024
        angle = np.arctan2(p[:, 2], p[:, 0])
        wx, wy = (angle * CYLINDER_RADIUS + 16) * TEXTURE_PX_PER_UNIT % 1024, (p[:, 1] + 4) * TEXTURE_PX_PER_UNIT % 1024
        g = cv2.remap(
            ground, gx.astype(np.float32).reshape(SIZE, SIZE), gy.astype(np.float32).reshape(SIZE, SIZE), cv2.INTER_LINEAR
        )
        w = cv2.remap(
            wall, wx.astype(np.float32).reshape(SIZE, SIZE), wy.astype(np.float32).reshape(SIZE, SIZE), cv2.INTER_LINEAR
        )
        grey = np.where(on_ground.reshape(SIZE, SIZE), 0.3 + 0.5 * g, 0.2 + 0.7 * w)
        frames.append(np.repeat(grey[..., None], 3, axis=2))
    return np.stack(frames).astype(np.float32)


@pytest.fixture(scope="module")
def orbit_clip():
    az = np.radians(np.linspace(-110.0, -50.0, 16))
    c2w = np.stack([look_at_gl([2.0 * np.cos(a), 1.1, 2.0 * np.sin(a)], [0.0, 0.6, 0.0]) for a in az])
    k = np.array([[FOCAL_PX, 0, SIZE / 2], [0, FOCAL_PX, SIZE / 2], [0, 0, 1.0]])
    smoke = np.zeros((len(c2w), SIZE, SIZE), bool)
    smoke[:, 30:60, 40:56] = True  # a region no feature may come from
    return render_set(c2w, k), smoke, c2w


def test_reconstruct_recovers_the_focal_and_the_relative_rotations(orbit_clip):
    frames, smoke, c2w = orbit_clip
    rec = reconstruct(frames, smoke, replace(CameraConfig(), colmap_runs=2))
    assert rec is not None and rec.registered.all()
    assert len(rec.run_focals) == 2 and rec.points > 100
    assert rec.focal == pytest.approx(FOCAL_PX, rel=0.05)
    est = opencv_to_opengl(rec.c2w)
    # the ends turn 60 deg apart: a focal a few percent off turns them a degree or two less or more
    for (i, j), limit in (((0, 15), 2.5), ((3, 9), 1.0), ((7, 8), 0.3)):
        rel_est = est[i, :3, :3].T @ est[j, :3, :3]
        rel_gt = c2w[i, :3, :3].T @ c2w[j, :3, :3]
        assert rotation_angle_deg(rel_gt.T @ rel_est) < limit
    assert np.isfinite(rec.error_px) and rec.error_px < 1.0 and rec.scene_depth > 0


def test_mappings_at_once_give_the_models_they_give_one_after_the_other(orbit_clip):
    frames, smoke, _ = orbit_clip
    config = replace(CameraConfig(), colmap_runs=3)
    alone, at_once = reconstruct(frames, smoke, config, threads=1), reconstruct(frames, smoke, config, threads=2)
    assert alone is not None and at_once is not None
    assert at_once.run_focals == alone.run_focals and at_once.focal == alone.focal
    np.testing.assert_array_equal(at_once.c2w, alone.c2w)


def test_each_mapping_runs_in_a_process_of_its_own(orbit_clip, monkeypatch):
    """Mappings in threads of one process shared COLMAP's state (their models changed with how many ran at once,
    bench/results/colmap_processes.md): each one is a Python process, one per seed."""
    frames, smoke, _ = orbit_clip
    launched = []
    run = colmap.subprocess.run

    def record(command, **kwargs):
        launched.append(command)
        return run(command, **kwargs)

    monkeypatch.setattr(colmap.subprocess, "run", record)
    rec = reconstruct(frames, smoke, replace(CameraConfig(), colmap_runs=3, seed=4), threads=2)
    assert rec is not None and len(rec.run_focals) == 3
    assert sorted(c[-2] for c in launched) == ["4", "5", "6"]
    assert all(c[:3] == [sys.executable, "-m", "wildsmoke.cameras.colmap"] for c in launched)


def test_a_failed_mapping_process_is_an_error_naming_its_seed(tmp_path):
    with pytest.raises(RuntimeError, match=r"COLMAP's mapping \(seed 7\) failed"):
        _mapping_process(tmp_path / "missing" / "database.db", 7, 3)


def test_no_model_from_a_featureless_clip():
    frames = np.full((6, 48, 48, 3), 0.5, np.float32)
    assert reconstruct(frames, np.zeros((6, 48, 48), bool), replace(CameraConfig(), colmap_runs=1)) is None


def test_background_masks_drop_the_dilated_smoke_and_the_border():
    smoke = np.zeros((1, 100, 100), bool)
    smoke[0, 40:50, 40:50] = True
    keep = background_masks(smoke, replace(CameraConfig(), mask_dilate=0.03, border=0.05))[0]
    assert keep.dtype == np.uint8 and set(np.unique(keep)) == {0, 255}
    assert (keep[37:53, 37:53] == 0).all() and keep[35, 45] == 255  # 3 px of dilation
    assert (keep[:5] == 0).all() and (keep[:, -5:] == 0).all() and keep[5, 20] == 255


def _model(registered: int, focal: float):
    camera = SimpleNamespace(params=np.array([focal, 0.0, 0.0]))
    return SimpleNamespace(num_reg_images=lambda: registered, cameras={1: camera})


def test_consensus_keeps_the_median_focal_of_the_models_registering_most():
    models = [_model(64, 100.0), _model(64, 130.0), _model(20, 110.0), _model(63, 90.0), _model(64, 120.0)]
    assert 63 >= CONSENSUS_SHARE * 64 > 20
    chosen = _consensus(models, 64)  # the 20-keyframe model takes no part: 90, 100, 120, 130
    assert chosen.cameras[1].params[0] == 100.0  # the lower median of four
    assert _consensus([], 64) is None
    assert _consensus([_model(2, 100.0)], 64) is None  # fewer than MIN_MODEL_KEYFRAMES
