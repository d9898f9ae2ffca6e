"""wildsmoke.views: orbit poses, clips and weights, the builtin view generator, the SV4D import,
the density ray marcher and the scores. Synthetic data made here; ``slow`` tests read ../shared/data."""

import math

import numpy as np
import pytest
from scipy.ndimage import map_coordinates

from tests.conftest import SHARED_DATA
from wildsmoke.core.imaging import resize_stack
from wildsmoke.core.metrics import psnr
from wildsmoke.render.volume import fit_shading, light_transmittance, render_density
from wildsmoke.views.lift import MIN_FRAME_POINTS, builtin
from wildsmoke.views.schedule import ViewsConfig, clips, frame_weights, orbit_pose
from wildsmoke.views.scores import contact_sheet, view_scores
from wildsmoke.views.sv4d import import_clips, import_sv4d


# ---------------------------------------------------------------------------------------------
# Helpers: cameras and a small smoke volume
# ---------------------------------------------------------------------------------------------
def look_at(eye, target, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """OpenGL camera-to-world (4,4) at ``eye`` looking at ``target``."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    forward = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    c2w = np.eye(4)
    c2w[:3, 0], c2w[:3, 1], c2w[:3, 2], c2w[:3, 3] = right, np.cross(right, forward), -forward, eye
    return c2w


def project(point, c2w, k) -> np.ndarray:
    """(u, v) of a world point, by the convention of DESIGN.md."""
    x = c2w[:3, :3].T @ (np.asarray(point, float) - c2w[:3, 3])
    return np.array([k[0, 0] * x[0] / -x[2] + k[0, 2], k[1, 2] - k[1, 1] * x[1] / -x[2]])


SIZE = 48
K = np.array([[60.0, 0.0, SIZE / 2], [0.0, 60.0, SIZE / 2], [0.0, 0.0, 1.0]])
N = 24
VOXEL = 1.0 / N
GRID_LO = np.full(3, -0.5)
SIGMA = 6.0
CENTRES = -0.5 + (np.arange(N) + 0.5) * VOXEL  # cell centres along each axis


def blob_density(*blobs) -> np.ndarray:
    """(N,N,N) sum of Gaussian blobs, each (centre (3,), sigma, peak)."""
    x, y, z = np.meshgrid(CENTRES, CENTRES, CENTRES, indexing="ij")
    out = np.zeros((N, N, N), np.float32)
    for centre, sigma, peak in blobs:
        out += peak * np.exp(-((x - centre[0]) ** 2 + (y - centre[1]) ** 2 + (z - centre[2]) ** 2) / (2 * sigma**2))
    return out


def sample_points(density, count=200, seed=0) -> np.ndarray:
    """Jittered cell centres above 1% of the maximum, like the development points of the brief."""
    rng = np.random.default_rng(seed)
    cells = np.argwhere(density > 0.01 * density.max())
    pick = cells[rng.choice(len(cells), min(count, len(cells)), replace=False)]
    return GRID_LO + (pick + rng.random(pick.shape)) * VOXEL


def render(density, c2w, **settings):
    """(smoke, alpha) (SIZE, SIZE) of a test volume from camera ``c2w``, light 0.4, ambient 0.5."""
    settings = {"light": 0.4, "ambient": 0.5} | settings
    return render_density(density, GRID_LO, VOXEL, SIGMA, c2w, K, SIZE, SIZE, **settings)


def render_all(density, poses):
    """(smoke, alpha) (len(poses), ...) of ``density`` from each camera (poses may be nested)."""
    out = [render_all(density, p) if np.ndim(p) == 3 else render(density, p) for p in poses]
    return np.array([o[0] for o in out]), np.array([o[1] for o in out])


def unchanged(images, count):
    """The baseline: the input frames (T,H,W) reused for ``count`` views -> (T,count,H,W)."""
    return np.repeat(images[:, None], count, axis=1)


CAMERA = look_at([0.0, 0.25, 1.8], [0.0, 0.0, 0.0])


# ---------------------------------------------------------------------------------------------
# orbit_pose
# ---------------------------------------------------------------------------------------------
def test_orbit_zero_is_identity():
    centre = np.array([0.1, -0.2, 0.3])
    np.testing.assert_allclose(orbit_pose(CAMERA, centre, 0.0, 0.0), CAMERA, atol=1e-12)


@pytest.mark.parametrize("azimuth, elevation", [(10.0, 0.0), (-30.0, 0.0), (20.0, 15.0), (90.0, -10.0)])
def test_orbit_keeps_pivot_at_its_pixel(azimuth, elevation):
    pivot = np.array([0.05, 0.1, -0.1])
    looking = look_at([0.3, 0.4, 2.0], pivot)
    pose = orbit_pose(looking, pivot, azimuth, elevation)
    np.testing.assert_allclose(project(pivot, pose, K), [SIZE / 2, SIZE / 2], atol=1e-9)
    # Any point of the rigidly turned rig keeps its pixel too, and the distance to the pivot is kept.
    turned = orbit_pose(CAMERA, pivot, azimuth, elevation)
    np.testing.assert_allclose(project(pivot, turned, K), project(pivot, CAMERA, K), atol=1e-9)
    assert np.linalg.norm(pose[:3, 3] - pivot) == pytest.approx(np.linalg.norm(looking[:3, 3] - pivot))
    np.testing.assert_allclose(pose[:3, :3].T @ pose[:3, :3], np.eye(3), atol=1e-12)


def test_orbit_90_about_y():
    camera = look_at([0.0, 0.0, 5.0], [0.0, 0.0, 0.0])
    np.testing.assert_allclose(camera[:3, :3], np.eye(3), atol=1e-12)
    pose = orbit_pose(camera, np.zeros(3), 90.0)
    np.testing.assert_allclose(pose[:3, 3], [5.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(-pose[:3, 2], [-1.0, 0.0, 0.0], atol=1e-12)  # looks back at the origin
    np.testing.assert_allclose(pose[:3, 1], [0.0, 1.0, 0.0], atol=1e-12)  # up stays up
    # About a pivot off the origin: the camera moves on the circle about the pivot.
    pose = orbit_pose(camera, np.array([0.0, 0.0, 1.0]), 90.0)
    np.testing.assert_allclose(pose[:3, 3], [4.0, 0.0, 1.0], atol=1e-12)


# ---------------------------------------------------------------------------------------------
# clips and frame weights
# ---------------------------------------------------------------------------------------------
def test_clips_known_answer():
    assert clips(64) == [(0, 20), (20, 40), (40, 60), (60, 63)]
    assert clips(21) == [(0, 20)]
    assert clips(22) == [(0, 20), (20, 21)]
    assert clips(1) == [(0, 0)]
    assert clips(0) == []


@pytest.mark.parametrize("total", [1, 2, 5, 20, 21, 22, 41, 42, 100, 270])
@pytest.mark.parametrize("length", [2, 5, 21])
def test_clips_overlap_by_one_and_cover(total, length):
    result = clips(total, length)
    assert result[0][0] == 0 and result[-1][1] == total - 1
    for (first_a, last_a), (first_b, _) in zip(result, result[1:]):
        assert first_b == last_a  # the last frame of a clip is the first of the next
        assert last_a - first_a + 1 == length  # only the last clip may be shorter
    assert all(1 <= last - first + 1 <= length for first, last in result)
    covered = sorted({t for first, last in result for t in range(first, last + 1)})
    assert covered == list(range(total))


def test_clips_rejects_length_below_two():
    with pytest.raises(ValueError, match="length"):
        clips(10, 1)


def test_frame_weights():
    w = frame_weights(64)
    assert w.shape == (64,)
    for first, last in clips(64):
        assert w[first] == pytest.approx(1.0)  # each clip's conditioning frame
        own = last + 1 if last == 63 else last  # a shared last frame belongs to the next clip
        assert np.all(np.diff(w[first:own]) < 0)  # decaying within the clip
    assert w[1] == pytest.approx(math.exp(-0.02))
    assert w[20] == pytest.approx(1.0) and w[19] == pytest.approx(math.exp(-0.02 * 19))
    floored = frame_weights(64, length=21, decay=5.0, min_weight=0.3)
    assert np.all(floored >= 0.3 - 1e-7) and floored[10] == pytest.approx(0.3, abs=1e-6)
    with pytest.raises(ValueError):
        frame_weights(10, min_weight=1.5)


# ---------------------------------------------------------------------------------------------
# render_density
# ---------------------------------------------------------------------------------------------
def test_render_density_uniform_box_known_answer():
    density = np.ones((10, 10, 10), np.float32)
    voxel, sigma = 0.1, 2.0
    lo = np.full(3, -0.5)
    camera = look_at([0.0, 0.0, 3.0], [0.0, 0.0, 0.0])
    k = np.array([[20.0, 0, 8.0], [0, 20.0, 8.0], [0, 0, 1.0]])  # the grid spans about 7 of 16 px
    smoke, alpha = render_density(density, lo, voxel, sigma, camera, k, 16, 16, light=0.0, ambient=0.7)
    # The centre ray crosses the hull of the cell centres: (10 - 1) * voxel.
    expected = 1.0 - math.exp(-sigma * 9 * voxel)
    centre = alpha[7:9, 7:9]
    np.testing.assert_allclose(centre, expected, rtol=2e-3)
    np.testing.assert_allclose(smoke, 0.7 * alpha, atol=1e-6)  # ambient only: radiance = ambient * alpha
    assert alpha[0, 0] == 0.0  # misses the grid


def test_light_transmittance_decays_downwards():
    density = np.ones((3, 5, 3))
    t = light_transmittance(density, 0.2, 1.0)
    np.testing.assert_allclose(t[1, 4, 1], math.exp(-0.1))  # half a cell below the top
    np.testing.assert_allclose(t[1, 0, 1], math.exp(-0.9))
    assert np.all(np.diff(t, axis=1) > 0)


def reference_render(density, c2w, k, pixel, light, ambient, samples=4000):
    """Slow obviously-correct march of one pixel: fine uniform steps, scipy trilinear."""
    ray = np.array([(pixel[0] + 0.5 - k[0, 2]) / k[0, 0], (k[1, 2] - pixel[1] - 0.5) / k[1, 1], -1.0])
    d = c2w[:3, :3] @ ray
    d /= np.linalg.norm(d)
    t = np.linspace(0.0, 4.0, samples)
    dt = t[1] - t[0]
    idx = ((c2w[:3, 3] + t[:, None] * d - GRID_LO) / VOXEL - 0.5).T
    inside = np.all((idx >= 0) & (idx <= N - 1), axis=0)
    rho = map_coordinates(density, idx, order=1, mode="nearest") * inside
    shade = map_coordinates(light_transmittance(density, VOXEL, SIGMA), idx, order=1, mode="nearest")
    tau = rho * SIGMA * dt
    trans = np.exp(-(np.cumsum(tau) - tau))
    return float((trans * (1 - np.exp(-tau)) * (ambient + light * shade)).sum()), float(1 - np.exp(-tau.sum()))


def test_render_density_matches_reference():
    density = blob_density(([0.1, 0.05, 0.0], 0.12, 1.5), ([-0.15, -0.1, 0.1], 0.08, 2.0))
    smoke, alpha = render(density, CAMERA, step=0.25)
    for pixel in [(24, 24), (20, 27), (30, 20), (16, 30)]:
        ref_smoke, ref_alpha = reference_render(density, CAMERA, K, pixel, 0.4, 0.5)
        assert alpha[pixel[1], pixel[0]] == pytest.approx(ref_alpha, abs=3e-3)
        assert smoke[pixel[1], pixel[0]] == pytest.approx(ref_smoke, abs=3e-3)


def test_fit_shading_recovers_coefficients():
    density = blob_density(([0.0, 0.0, 0.0], 0.15, 2.0))
    key, alpha = render(density, CAMERA, light=1.0, ambient=0.0)
    target, _ = render(density, CAMERA, light=0.3, ambient=0.6)
    assert fit_shading(key, alpha, target) == pytest.approx((0.3, 0.6), abs=1e-4)


# ---------------------------------------------------------------------------------------------
# builtin
# ---------------------------------------------------------------------------------------------
def test_builtin_beats_unchanged_input_on_non_symmetric_blobs():
    # A blob at the centre and one nearer the camera and to the side: turning the camera moves them apart.
    density = blob_density(([0.0, 0.0, -0.05], 0.09, 2.0), ([0.15, 0.12, 0.2], 0.06, 3.0), ([-0.12, -0.15, 0.0], 0.05, 2.5))
    frames = [orbit_pose(CAMERA, np.zeros(3), a) for a in (0.0, -15.0)]
    smoke, alpha = render_all(density, frames)
    points = sample_points(density)
    config = ViewsConfig(offsets=(-20.0, 20.0, 30.0))
    out = builtin(smoke, alpha, np.array(frames), K, points, config)
    assert out.images.shape == (2, 3, SIZE, SIZE) and out.c2w.shape == (2, 3, 4, 4)
    centre = points.mean(axis=0)
    np.testing.assert_allclose(out.c2w[1, 2], orbit_pose(frames[1], centre, 30.0))
    true_smoke, true_alpha = render_all(density, [[orbit_pose(c, centre, o) for o in config.offsets] for c in frames])
    scores = view_scores(out.images, out.alpha, true_smoke, true_alpha, config.offsets)
    baseline = view_scores(unchanged(smoke, 3), unchanged(alpha, 3), true_smoke, true_alpha, config.offsets)
    for offset in scores:
        for metric in ("smoke_psnr", "alpha_psnr", "smoke_ssim", "alpha_ssim"):
            assert scores[offset][metric] > baseline[offset][metric], (offset, metric, scores[offset], baseline[offset])
    assert scores["30"]["alpha_psnr"] > baseline["30"]["alpha_psnr"] + 2.0


def test_builtin_symmetric_column_stays_put():
    # A vertical cylinder on the orbit axis looks (almost: it is voxelised) the same from every azimuth.
    x, y, z = np.meshgrid(CENTRES, CENTRES, CENTRES, indexing="ij")
    density = ((np.hypot(x, z) < 0.18) & (np.abs(y) < 0.3)).astype(np.float32) * 2.0
    smoke, alpha = render_all(density, [CAMERA])
    axis = np.array([[0.0, 0.0, 0.0]])
    exact = builtin(smoke, alpha, CAMERA[None], K, axis, ViewsConfig(depth_spread=0.0))
    for i in range(len(exact.offsets)):
        assert psnr(exact.alpha[0, i], alpha[0]) > 40.0
        assert psnr(exact.images[0, i], smoke[0]) > 40.0
    hedged = builtin(smoke, alpha, CAMERA[None], K, axis)
    for i, pose in enumerate(hedged.c2w[0]):
        true_smoke, true_alpha = render(density, pose)
        assert psnr(hedged.alpha[0, i], true_alpha) > psnr(alpha[0], true_alpha)
        assert psnr(hedged.images[0, i], true_smoke) > psnr(smoke[0], true_smoke)


def test_builtin_is_equivariant_under_a_similarity():
    # The real pipeline's world is a similarity of the truth's (y up kept): the views must not change.
    density = blob_density(([0.05, 0.0, 0.0], 0.1, 2.0), ([-0.1, 0.1, 0.15], 0.06, 3.0))
    frames = np.array([orbit_pose(CAMERA, np.zeros(3), a) for a in (0.0, -10.0)])
    smoke, alpha = render_all(density, frames)
    points = sample_points(density)
    sim = orbit_pose(np.eye(4), np.zeros(3), 37.0)
    sim[:3, :3] *= 0.7
    sim[:3, 3] = [0.3, -0.2, 1.0]
    moved = sim @ frames
    moved[:, :3, :3] /= 0.7  # camera rotations stay orthonormal
    out = builtin(smoke, alpha, frames, K, points)
    out_moved = builtin(smoke, alpha, moved, K, points @ sim[:3, :3].T + sim[:3, 3])
    np.testing.assert_allclose(out_moved.alpha, out.alpha, atol=1e-4)
    np.testing.assert_allclose(out_moved.images, out.images, atol=1e-4)


def test_builtin_zero_offset_reproduces_input():
    density = blob_density(([0.05, 0.0, 0.0], 0.1, 2.0), ([-0.1, 0.1, 0.1], 0.06, 2.0))
    smoke, alpha = render_all(density, [CAMERA])
    out = builtin(smoke, alpha, CAMERA[None], K, sample_points(density), ViewsConfig(offsets=(0.0,)))
    assert psnr(out.alpha[0, 0], alpha[0]) > 50.0
    assert psnr(out.images[0, 0], smoke[0]) > 50.0


def test_builtin_takes_depths_from_each_frames_own_points():
    # The smoke has moved since the initial points were taken: towards the camera and aside.
    start = blob_density(([0.0, 0.0, 0.0], 0.08, 3.0))
    now = blob_density(([0.12, 0.0, 0.25], 0.08, 3.0))
    smoke, alpha = render_all(now, [CAMERA])
    initial, current = sample_points(start), sample_points(now)
    config = ViewsConfig(offsets=(20.0, 30.0))
    stale = builtin(smoke, alpha, CAMERA[None], K, initial, config)
    fresh = builtin(smoke, alpha, CAMERA[None], K, initial, config, frame_points=[current])
    np.testing.assert_allclose(fresh.c2w, stale.c2w)  # the orbit centre is still the initial points'
    true_smoke, true_alpha = render_all(now, stale.c2w[0])
    for i in range(2):
        assert psnr(fresh.images[0, i], true_smoke[i]) > psnr(stale.images[0, i], true_smoke[i]) + 3.0
        assert psnr(fresh.alpha[0, i], true_alpha[i]) > psnr(stale.alpha[0, i], true_alpha[i]) + 3.0


def test_builtin_frame_points_fall_back_to_the_initial_points():
    density = blob_density(([0.05, 0.0, 0.0], 0.1, 2.0), ([-0.1, 0.1, 0.15], 0.06, 3.0))
    smoke, alpha = render_all(density, [CAMERA, CAMERA])
    points = sample_points(density)
    plain = builtin(smoke, alpha, np.stack([CAMERA, CAMERA]), K, points)
    few = points[: MIN_FRAME_POINTS - 1] + 0.3  # too few to trust: ignored
    same = builtin(smoke, alpha, np.stack([CAMERA, CAMERA]), K, points, frame_points=[points[:0], few])
    np.testing.assert_array_equal(same.images, plain.images)
    np.testing.assert_array_equal(same.alpha, plain.alpha)
    with pytest.raises(ValueError, match="frame_points"):
        builtin(smoke, alpha, np.stack([CAMERA, CAMERA]), K, points, frame_points=[points])


def test_builtin_empty_and_opaque_frames():
    smoke = np.zeros((3, SIZE, SIZE), np.float32)
    alpha = np.zeros_like(smoke)
    alpha[1, 10:30, 15:35] = 1.0  # fully opaque (tau would be Inf)
    smoke[1, 10:30, 15:35] = 0.8
    alpha[2] = 1.0  # opaque everywhere
    smoke[2] = 1.0
    points = np.array([[0.0, 0.0, 0.0], [0.05, 0.0, 0.0]])
    out = builtin(smoke, alpha, np.repeat(CAMERA[None], 3, 0), K, points)
    for array in (out.images, out.alpha):
        assert np.all(np.isfinite(array)) and array.min() >= 0.0 and array.max() <= 1.0
    assert not out.alpha[0].any() and not out.images[0].any()  # empty in, empty out
    assert out.alpha[1].max() > 0.99 and out.alpha[1].mean() > 0.1
    assert np.all(out.images <= out.alpha + 1e-6)  # colour <= 1
    assert out.alpha[2, :, 10:38, 10:38].min() > 0.99


def test_builtin_rejects_bad_input():
    smoke = np.zeros((2, 8, 8), np.float32)
    with pytest.raises(ValueError, match="c2w"):
        builtin(smoke, smoke, np.eye(4)[None], K, np.zeros((1, 3)))
    with pytest.raises(ValueError, match="points"):
        builtin(smoke, smoke, np.stack([np.eye(4)] * 2), K, np.zeros((0, 3)))
    with pytest.raises(ValueError, match="depth_spread"):
        builtin(smoke, smoke, np.stack([np.eye(4)] * 2), K, np.zeros((1, 3)), ViewsConfig(depth_spread=-1.0))


# ---------------------------------------------------------------------------------------------
# import_sv4d
# ---------------------------------------------------------------------------------------------
def white_clip(alpha, colour):
    """(t,S,S,3) RGB on white of grey smoke of the given opacity and colour."""
    observed = 1.0 - alpha + colour * alpha
    return np.repeat(observed[..., None], 3, axis=-1).astype(np.float32)


def test_import_sv4d_recovers_opacity_and_pads_to_working_size():
    t, side = 5, 64
    yy, xx = np.mgrid[0:side, 0:side]
    alpha = np.stack([np.clip(1.2 * np.exp(-((xx - 20 - 3 * i) ** 2 + (yy - 30) ** 2) / 60.0), 0, 1) for i in range(t)])
    offsets = (-10.0, 10.0, 20.0, 30.0)
    videos = {o: white_clip(alpha * (1 - 0.1 * j), 0.3) for j, o in enumerate(offsets)}
    images, opacity = import_sv4d(videos, (32, 48), offsets, smoke_colour=0.3)
    assert images.shape == opacity.shape == (t, 4, 32, 48)
    expected = resize_stack(alpha.astype(np.float32), (32, 32))
    np.testing.assert_allclose(opacity[:, 0, :, 8:40], expected, atol=1e-5)
    np.testing.assert_allclose(opacity[:, 1, :, 8:40], 0.9 * expected, atol=1e-5)
    np.testing.assert_allclose(images, 0.3 * opacity, atol=1e-6)
    assert not opacity[:, :, :, :8].any() and not opacity[:, :, :, 40:].any()  # never seen by SV4D


def test_import_sv4d_dark_smoke_default_and_missing_views():
    alpha = np.full((3, 16, 16), 0.4)
    videos = {-10.0: white_clip(alpha, 0.0), 10.0: white_clip(alpha, 0.0)}
    images, opacity = import_sv4d(videos, (16, 16), offsets=(-10.0, 10.0))
    np.testing.assert_allclose(opacity, 0.4, atol=1e-5)
    assert not images.any()
    with pytest.raises(ValueError, match=r"20\.0, 30\.0"):
        import_sv4d(videos, (16, 16))
    with pytest.raises(ValueError, match="square"):
        import_sv4d({-10.0: np.ones((3, 16, 20, 3)), 10.0: np.ones((3, 16, 20, 3))}, (16, 16), offsets=(-10.0, 10.0))


def test_import_clips_fills_every_frame_from_overlapping_clips_on_the_orbit_cameras():
    total, side = 41, 16  # two 21-frame clips overlapping by one frame
    offsets = (-10.0, 10.0)
    config = ViewsConfig(offsets=offsets)
    alpha = np.full((total, side, side), 0.4, np.float32)
    smoke = 0.3 * alpha
    start = np.eye(4)
    start[2, 3] = 2.0  # two units in front of the smoke, turning 2 deg a frame
    c2w = np.stack([orbit_pose(start, np.zeros(3), 2.0 * t) for t in range(total)])
    asked = []

    def clip_videos(first, last):
        asked.append((first, last))
        return {o: white_clip(np.full((last - first + 1, side, side), 0.4 if o < 0 else 0.2), 0.3) for o in offsets}

    views = import_clips(smoke, alpha, c2w, np.zeros((5, 3)), config, clip_videos)
    assert asked == clips(total, config.clip_length)
    assert views.images.shape == views.alpha.shape == (total, 2, side, side) and views.c2w.shape == (total, 2, 4, 4)
    np.testing.assert_allclose(views.alpha[:, 0], 0.4, atol=1e-5)
    np.testing.assert_allclose(views.alpha[:, 1], 0.2, atol=1e-5)
    np.testing.assert_allclose(views.c2w[7, 1], orbit_pose(c2w[7], np.zeros(3), 10.0, config.elevation_deg))


# ---------------------------------------------------------------------------------------------
# Scores, preview, layering
# ---------------------------------------------------------------------------------------------
def test_contact_sheet_layout():
    images = np.random.default_rng(1).random((10, 4, 8, 12)).astype(np.float32) * 1.5
    sheet = contact_sheet(images, np.zeros((10, 8, 12), np.float32), frames=6)
    assert sheet.shape == (6 * 8, 5 * 12)
    assert sheet.min() >= 0.0 and sheet.max() <= 1.0
    assert not sheet[:, :12].any()  # first column: the input


# ---------------------------------------------------------------------------------------------
# Acceptance on the development scene (slow: reads ../shared/data)
# ---------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def dev_light():
    path = SHARED_DATA / "dev_light" / "gt.npz"
    if not path.exists():
        pytest.skip(f"{path} not found")
    return dict(np.load(path))


def gt_points(gt, count=200, seed=0):
    rng = np.random.default_rng(seed)
    density = gt["density"][0].astype(np.float32)
    cells = np.argwhere(density > 0.01 * density.max())
    pick = cells[rng.choice(len(cells), count, replace=False)]
    return gt["grid_lo"] + (pick + rng.random(pick.shape)) * float(gt["voxel"])


# SHADING_LIGHT and SHADING_AMBIENT were fitted on dev_light's input frames, so a refit there only
# restates them. toy (light smoke, seed 1) and dev_dense (dense smoke, seed 3) come from the same
# independent generator (../shared/data/README.md) and were not used for the fit: they measure how
# the constants carry over. Our own generator (wildsmoke/suite/synthetic.py) cannot: it renders with
# render_density and these very constants. Floors (opacity, smoke PSNR, dB) about 3 dB under what
# 2177105 measured on the frames below: toy 57.7 / 53.5, dev_dense 46.6 / 38.9; the best flat grey
# (one radiance per unit opacity, no self-shadowing) scores 38.3 and 30.5.
HELD_OUT_FLOORS = {"toy": (54.0, 50.0), "dev_dense": (43.0, 35.5)}
SHADOW_GAIN_DB = 6.0  # the top-light shadowing must beat the best flat grey by this much (15.2 and 8.3 dB measured)


@pytest.mark.slow
@pytest.mark.parametrize("scene", sorted(HELD_OUT_FLOORS))
def test_render_density_shading_fitted_on_dev_light_reproduces_other_scenes(scene):
    path = SHARED_DATA / scene / "gt.npz"
    if not path.exists():
        pytest.skip(f"{path} not found")
    gt = dict(np.load(path))
    frames = list(range(0, len(gt["c2w"]), 8))
    h, w = gt["alpha_input"].shape[1:]
    args = (gt["grid_lo"], float(gt["voxel"]), float(gt["sigma_scale"]))
    renders = [render_density(gt["density"][t], *args, gt["c2w"][t], gt["K"], h, w) for t in frames]  # default shading
    smoke, alpha = np.array([r[0] for r in renders]), np.array([r[1] for r in renders])
    true_smoke, true_alpha = gt["smoke_input"][frames].astype(np.float32), gt["alpha_input"][frames].astype(np.float32)
    flat_grey = float((alpha * true_smoke).sum() / (alpha**2).sum())  # least squares
    alpha_floor, smoke_floor = HELD_OUT_FLOORS[scene]
    assert psnr(alpha, true_alpha) > alpha_floor
    assert psnr(smoke, true_smoke) > smoke_floor
    assert psnr(smoke, true_smoke) > psnr(flat_grey * alpha, true_smoke) + SHADOW_GAIN_DB


@pytest.mark.slow
def test_builtin_beats_unchanged_input_on_dev_light(dev_light):
    gt = dev_light
    frames = np.arange(0, len(gt["c2w"]), 4)
    h, w = gt["alpha_input"].shape[1:]
    smoke, alpha = gt["smoke_input"][frames].astype(np.float32), gt["alpha_input"][frames].astype(np.float32)
    points = gt_points(gt)
    config = ViewsConfig()
    out = builtin(smoke, alpha, gt["c2w"][frames], gt["K"], points, config)
    args = (gt["grid_lo"], float(gt["voxel"]), float(gt["sigma_scale"]))
    truth = [[render_density(gt["density"][t], *args, pose, gt["K"], h, w) for pose in out.c2w[i]] for i, t in enumerate(frames)]
    true_smoke = np.array([[v[0] for v in row] for row in truth])
    true_alpha = np.array([[v[1] for v in row] for row in truth])
    count = len(config.offsets)
    scores = view_scores(out.images, out.alpha, true_smoke, true_alpha, config.offsets)
    baseline = view_scores(unchanged(smoke, count), unchanged(alpha, count), true_smoke, true_alpha, config.offsets)
    for offset in scores:
        for metric in ("smoke_psnr", "alpha_psnr", "smoke_ssim", "alpha_ssim"):
            assert scores[offset][metric] > baseline[offset][metric], (offset, metric, scores[offset], baseline[offset])
        assert scores[offset]["smoke_psnr"] > baseline[offset]["smoke_psnr"] + 1.0


def test_evaluate_views_scores_views_that_are_the_truth_as_nearly_perfect():
    """Views rendered from the GT density at their own cameras, in the GT world: the scores are the renderer's agreement."""
    from wildsmoke.views.evaluation import evaluate_views

    total, side, offsets = 4, 24, (-10.0, 10.0)  # four centres on an arc: the alignment is determined
    density = np.zeros((8, 8, 8), np.float32)
    density[2:6, 1:7, 2:6] = 1.0
    grid_lo, voxel, sigma = np.full(3, -0.4), 0.1, 4.0
    k = np.array([[30.0, 0, side / 2], [0, 30.0, side / 2], [0, 0, 1]])
    start = np.eye(4)
    start[2, 3] = 2.0
    c2w = np.stack([orbit_pose(start, np.zeros(3), 15.0 * t) for t in range(total)])
    view_c2w = np.stack([[orbit_pose(c2w[t], np.zeros(3), o) for o in offsets] for t in range(total)])
    light, ambient = 0.35, 0.6

    def render(pose):
        return render_density(density, grid_lo, voxel, sigma, pose, k, side, side, light=light, ambient=ambient)

    views = [[render(view_c2w[t, v]) for v in range(2)] for t in range(total)]
    images = np.array([[s for s, _ in row] for row in views], np.float32)
    alpha = np.array([[a for _, a in row] for row in views], np.float32)
    smoke = np.stack([render(c2w[t])[0] for t in range(total)])
    gt = {"c2w": c2w, "density": np.stack([density] * total), "grid_lo": grid_lo, "voxel": voxel, "sigma_scale": sigma,
          "video": np.zeros((total, side, side, 3)), "K": k, "smoke_input": smoke}  # fmt: skip
    metrics, alignment = evaluate_views(images, alpha, view_c2w, offsets, c2w, smoke, smoke, gt, np.arange(total))
    assert "alignment scale 1" in alignment and set(metrics["views"]) == {"-10", "10"}
    assert min(m["smoke_psnr"] for m in metrics["views"].values()) > 40.0
    assert metrics["frames_scored"] == [0, 1, 2, 3]


def test_the_change_score_tells_flicker_from_a_steady_error():
    rng = np.random.default_rng(0)
    truth = rng.uniform(0.2, 0.6, (5, 1, 12, 12))
    steady = truth + 0.05  # the same error every frame: each frame off, the changes exact
    flicker = truth + rng.choice([-0.05, 0.05], (5, 1, 1, 1))  # as far off, in a sign that changes from frame to frame
    scores = {name: view_scores(v, v, truth, truth, (10.0,))["10"] for name, v in (("steady", steady), ("flicker", flicker))}
    assert scores["steady"]["smoke_psnr"] == pytest.approx(scores["flicker"]["smoke_psnr"])
    assert scores["steady"]["smoke_change_psnr"] > scores["flicker"]["smoke_change_psnr"] + 20.0
    assert len(scores["steady"]["smoke_psnr_frames"]) == 5
    assert np.isnan(view_scores(truth[:1], truth[:1], truth[:1], truth[:1], (10.0,))["10"]["smoke_change_psnr"])
