"""Plane-sweep stereo (wildsmoke.cameras.stereo) on a textured plane filmed by known cameras."""

import cv2
import numpy as np
import pytest
import torch

from wildsmoke.cameras.stereo import StereoConfig, plane_sweep_depth, scene_distance

PLANE_DEPTH = 3.0
FOCAL_PX = 60.0
HEIGHT, WIDTH = 40, 56
# Half the plane (world x > FLAT_FROM) is one flat grey: nothing to match there.
FLAT_FROM = 0.6
# The sweep's range and planes: 1.5-12 world units, 48 planes (the plane's inverse depth, 1/3,
# sits between two planes: the parabola has to refine it).
RANGE = (1.5, 12.0)
CONFIG = StereoConfig(offsets=(-2, -1, 1, 2), planes=48, window=5, mask_dilate_px=1)


@pytest.fixture(autouse=True)
def one_thread():
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def cameras(frames=5, step=0.08):
    """OpenGL cameras looking down -z at the plane z = -PLANE_DEPTH, sliding along +x by ``step``."""
    c2w = np.tile(np.eye(4), (frames, 1, 1))
    c2w[:, 0, 3] = (np.arange(frames) - frames // 2) * step
    k = np.array([[FOCAL_PX, 0, WIDTH / 2], [0, FOCAL_PX, HEIGHT / 2], [0, 0, 1.0]])
    return c2w, k


def render_plane(c2w, k, seed=0):
    """Frames (T,H,W,3) of a plane z = -PLANE_DEPTH: a smooth random texture for world x < FLAT_FROM, flat beyond."""
    rng = np.random.default_rng(seed)
    texture = cv2.GaussianBlur(rng.random((256, 256)).astype(np.float32), (0, 0), 4.0)
    texture = (texture - texture.min()) / (texture.max() - texture.min())
    j, i = np.meshgrid(np.arange(WIDTH) + 0.5, np.arange(HEIGHT) + 0.5)
    frames = []
    for cam in c2w:
        # camera-space ray at depth PLANE_DEPTH (the plane is parallel to the image), then world
        x = (j - k[0, 2]) / k[0, 0] * PLANE_DEPTH + cam[0, 3]
        y = (k[1, 2] - i) / k[1, 1] * PLANE_DEPTH + cam[1, 3]
        grey = cv2.remap(texture, ((x + 2) * 64).astype(np.float32), ((y + 2) * 64).astype(np.float32), cv2.INTER_LINEAR)
        grey = np.where(x < FLAT_FROM, 0.2 + 0.6 * grey, 0.5)
        frames.append(np.repeat(grey[..., None], 3, axis=2))
    return np.stack(frames).astype(np.float32)


def textured(c2w, k, t):
    """Pixels of frame t that see the textured half (with a margin of the window)."""
    j = np.arange(WIDTH) + 0.5
    x = (j - k[0, 2]) / k[0, 0] * PLANE_DEPTH + c2w[t, 0, 3]
    return np.broadcast_to(x < FLAT_FROM - 0.2, (HEIGHT, WIDTH))


def test_depth_of_a_textured_plane_is_recovered_within_two_percent():
    c2w, k = cameras()
    depth, conf = plane_sweep_depth(render_plane(c2w, k), c2w, k, None, CONFIG, RANGE)
    t = 2
    tex = textured(c2w, k, t)
    measured = tex & np.isfinite(depth[t])
    assert measured.sum() > 0.8 * tex.sum()
    assert np.median(np.abs(depth[t][measured] / PLANE_DEPTH - 1)) < 0.01
    assert np.mean(np.abs(depth[t][measured] / PLANE_DEPTH - 1) < 0.02) > 0.95


def test_flat_texture_has_no_depth_and_zero_confidence():
    c2w, k = cameras()
    depth, conf = plane_sweep_depth(render_plane(c2w, k), c2w, k, None, CONFIG, RANGE)
    j = np.arange(WIDTH) + 0.5
    flat = np.broadcast_to((j - k[0, 2]) / k[0, 0] * PLANE_DEPTH + c2w[2, 0, 3] > FLAT_FROM + 0.2, (HEIGHT, WIDTH))
    assert np.isnan(depth[2][flat]).all()
    assert (conf[2][flat] == 0).all()


def test_confidence_is_finite_in_unit_range_and_depth_never_infinite():
    c2w, k = cameras()
    depth, conf = plane_sweep_depth(render_plane(c2w, k), c2w, k, None, CONFIG, RANGE)
    assert conf.dtype == np.float32 and depth.dtype == np.float32
    assert np.isfinite(conf).all() and conf.min() >= 0 and conf.max() <= 1
    assert not np.isinf(depth).any()
    assert (conf[np.isnan(depth)] == 0).all() and (conf[np.isfinite(depth)] > 0).all()


def test_smoke_pixels_are_excluded_and_do_not_corrupt_the_rest():
    c2w, k = cameras()
    frames = render_plane(c2w, k)
    masks = np.zeros(frames.shape[:3], np.float32)
    rng = np.random.default_rng(5)
    for t in range(len(frames)):  # a block of changing noise, a different place every frame: no consistent depth
        r0 = 8 + 3 * t
        masks[t, r0 : r0 + 10, 6:24] = 1.0
        frames[t, r0 : r0 + 10, 6:24] = rng.random((10, 18, 1))
    depth, _ = plane_sweep_depth(frames, c2w, k, masks, CONFIG, RANGE)
    assert np.isnan(depth[masks > 0.5]).all()
    good = textured(c2w, k, 2) & np.isfinite(depth[2])
    assert good.sum() > 0.5 * textured(c2w, k, 2).sum()
    assert np.mean(np.abs(depth[2][good] / PLANE_DEPTH - 1) < 0.02) > 0.95


def test_one_frame_or_no_baseline_gives_no_depth():
    c2w, k = cameras(frames=1)
    depth, conf = plane_sweep_depth(render_plane(c2w, k), c2w, k, None, CONFIG, RANGE)
    assert np.isnan(depth).all() and (conf == 0).all()
    c2w, k = cameras(frames=4, step=0.0)  # a static camera: every plane warps alike
    depth, conf = plane_sweep_depth(render_plane(c2w, k), c2w, k, None, CONFIG, RANGE)
    assert np.isnan(depth).all() and (conf == 0).all()


def test_bad_inputs_raise_naming_the_problem():
    c2w, k = cameras()
    frames = render_plane(c2w, k)
    with pytest.raises(ValueError, match="frames"):
        plane_sweep_depth(frames[..., 0], c2w, k)
    with pytest.raises(ValueError, match="c2w"):
        plane_sweep_depth(frames, c2w[:3], k)
    with pytest.raises(ValueError, match="masks"):
        plane_sweep_depth(frames, c2w, k, np.zeros((5, 4, 4)))
    with pytest.raises(ValueError, match="depth_range"):
        plane_sweep_depth(frames, c2w, k, None, CONFIG, (2.0, 1.0))
    with pytest.raises(ValueError, match="far"):
        StereoConfig(near=2.0, far=1.0)
    with pytest.raises(ValueError, match="odd"):
        StereoConfig(window=4)


def test_scene_distance_of_an_orbit_is_its_radius():
    angles = np.radians(np.linspace(-30, 30, 7))
    c2w = np.tile(np.eye(4), (7, 1, 1))
    for cam, a in zip(c2w, angles):  # orbit of radius 2 about (0, 0.5, 0), looking at it
        cam[:3, :3] = cv2.Rodrigues(np.array([0.0, a, 0.0]))[0]
        cam[:3, 3] = np.array([0.0, 0.5, 0.0]) + 2.0 * cam[:3, 2]
    assert scene_distance(c2w) == pytest.approx(2.0, rel=1e-6)


@pytest.mark.slow
def test_the_toys_builtin_cameras_carry_a_stereo_depth_that_agrees_with_dust3r():
    """The builtin cameras carry the sweep's depth of the background in their own world: after one
    median scale it matches DUSt3R's exact depth (bench/results/stereo.md measures it)."""
    from tests.conftest import SHARED_DATA
    from tests.test_cameras import load_frames, load_scene
    from wildsmoke.cameras.model import CameraConfig
    from wildsmoke.cameras.pointmaps import dust3r_geometry
    from wildsmoke.cameras.sfm import builtin
    from wildsmoke.io.dust3r import read_dust3r

    gt, masks = load_scene("toy")
    frames = load_frames("toy")[: len(masks)]
    cam = builtin(frames, masks, CameraConfig())
    depth = cam.depth
    assert depth.shape == masks.shape and depth.dtype == np.float32
    assert any(note.startswith("plane-sweep depth of the background at") for note in cam.notes)
    assert builtin(frames, masks, CameraConfig(stereo_size=0)).depth is None
    arrays = read_dust3r(SHARED_DATA / "toy" / "dust3r.npz", len(masks))
    geometry = dust3r_geometry(arrays["poses"], arrays["focals"], arrays["pp"], arrays["pts3d"], arrays["conf"], (96, 96))
    ok = (masks < 0.5) & np.isfinite(depth) & np.isfinite(geometry.depth)
    assert ok.sum() > 0.2 * (masks < 0.5).sum()  # measured 26% (COLMAP cameras, 64 planes)
    assert np.isnan(depth[masks > 0.5]).all()
    ratio = depth[ok] / geometry.depth[ok]
    assert np.mean(np.abs(ratio / np.median(ratio) - 1) < 0.05) > 0.7  # measured 86%
