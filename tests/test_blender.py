"""The asset in Blender: the camera conversion, and (interop, Blender installed) a scene Blender builds,
reads back and renders like our own renderer."""

import subprocess

import numpy as np
import pytest

from wildsmoke.io.asset import AssetCameras, Grid
from wildsmoke.io.blender import (
    BLENDER_ENV,
    SILHOUETTE_ALPHA,
    Y_UP_TO_Z_UP,
    blender_cameras,
    build_scene,
    find_blender,
    silhouette_iou,
)
from wildsmoke.io.vdb import write_vdb_sequence
from wildsmoke.suite.synthetic import look_at

WIDTH, HEIGHT = 64, 48
VOXEL, ORIGIN = 0.05, np.array([-0.5, -0.4, -0.45])
LEAF = 8  # voxels along a leaf's edge


def _cameras(frames: int, fps: float = 12.5) -> AssetCameras:
    """An arc of cameras at distance 3 around the origin, with an off-centre principal point."""
    c2w = np.stack([look_at(np.array([3 * np.sin(a), 0.4, 3 * np.cos(a)]), np.zeros(3)) for a in np.linspace(0, 0.6, frames)])
    k = np.array([[70.0, 0, 30.0], [0, 70.0, 26.0], [0, 0, 1]])
    return AssetCameras(c2w, np.repeat(k[None], frames, 0), WIDTH, HEIGHT, fps, frames)


def _blender_pixel(camera: dict, world_y_up: np.ndarray) -> np.ndarray:
    """Where Blender's camera (z-up world, lens and shift on a horizontal sensor fit) images a y-up point."""
    point = Y_UP_TO_Z_UP @ np.append(world_y_up, 1.0)
    local = np.linalg.inv(np.array(camera["matrix_world"])) @ point  # Blender cameras look along -z
    scale = camera["lens_mm"] / camera["sensor_width_mm"]
    x, y = scale * local[0] / -local[2] - camera["shift_x"], scale * local[1] / -local[2] - camera["shift_y"]
    return np.array([WIDTH * (0.5 + x), 0.5 * HEIGHT - WIDTH * y])


def test_blender_camera_images_points_where_the_asset_camera_does():
    cameras = _cameras(3)
    rng = np.random.default_rng(0)
    for camera, c2w, k in zip(blender_cameras(cameras.c2w, cameras.K, WIDTH, HEIGHT), cameras.c2w, cameras.K):
        for point in rng.uniform(-0.4, 0.4, (5, 3)):
            local = np.linalg.inv(c2w) @ np.append(point, 1.0)  # OpenGL: x right, y up, looking along -z
            expected = [k[0, 2] + k[0, 0] * local[0] / -local[2], k[1, 2] - k[1, 1] * local[1] / -local[2]]
            assert np.allclose(_blender_pixel(camera, point), expected, atol=1e-9)


def test_silhouette_iou_of_empty_and_disjoint_silhouettes_is_bounded():
    empty, full = np.zeros((4, 4)), np.ones((4, 4))
    assert silhouette_iou(empty, empty) == 0.0 and silhouette_iou(full, full) == 1.0
    half = np.zeros((4, 4))
    half[:2] = 2 * SILHOUETTE_ALPHA
    assert silhouette_iou(half, full) == 0.5 and silhouette_iou(half, 1 - full) == 0.0


def test_missing_blender_says_how_to_install_it(monkeypatch, tmp_path):
    monkeypatch.setenv("PATH", str(tmp_path))
    monkeypatch.delenv(BLENDER_ENV, raising=False)
    with pytest.raises(RuntimeError, match="Blender not found: install Blender 3.4"):
        find_blender()


def _blob_grid(frames: int) -> Grid:
    """A Gaussian puff rising one voxel a frame in a (20, 24, 18) grid, velocity up where it is."""
    ijk = np.stack(np.meshgrid(*(np.arange(n) for n in (20, 24, 18)), indexing="ij"), -1)
    density, velocity = np.zeros((frames, 20, 24, 18), np.float32), np.zeros((frames, 20, 24, 18, 3), np.float32)
    for t in range(frames):
        r2 = (((ijk - [10, 8 + t, 9]) / [3.5, 5.0, 3.0]) ** 2).sum(-1)
        density[t] = np.where(r2 < 4, np.exp(-0.5 * r2), 0.0)
        velocity[t, ..., 1] = np.where(density[t] > 0, 0.05, 0.0)
    return Grid(density, velocity, ORIGIN, VOXEL)


@pytest.mark.interop
def test_blender_builds_reads_back_and_renders_the_scene_like_our_renderer(tmp_path):
    frames = 4
    grid, cameras = _blob_grid(frames), _cameras(frames)
    paths = write_vdb_sequence(tmp_path / "vdb", grid.density, grid.velocity, ORIGIN, VOXEL)
    sim = write_vdb_sequence(tmp_path / "vdb_sim", grid.density[:3], grid.velocity[:3], ORIGIN, VOXEL)
    entry = {"files": frames, "frame_start": 1, "frames_per_file": 1.0}
    sequences = {
        "reconstruction": {"first_file": str(paths[0]), "saved_file": "//../vdb/density.0001.vdb", **entry},
        "wind": {**entry, "first_file": str(sim[0]), "saved_file": "//../vdb_sim/density.0001.vdb", "files": 3, "frame_start": 3},
    }
    inputs = np.full((frames, HEIGHT, WIDTH, 3), 0.5, np.float32)
    report, preview = build_scene(tmp_path / "blender", grid, cameras, inputs, sequences, threads=2)
    found = report["blender"]
    assert (tmp_path / "blender" / "scene.blend").stat().st_size > 0
    # the simulation (frames 3..5) plays to its end, past the reconstruction's 4 frames
    assert found["fps"] == pytest.approx(12.5) and (found["frame_start"], found["frame_end"]) == (1, 5)
    assert found["volumes"]["wind"]["rendered"] is False and found["volumes"]["wind"]["frame_start"] == 3
    assert found["camera"]["lens_mm"] == pytest.approx(70.0 * 36.0 / WIDTH)
    volume = found["volumes"]["reconstruction"]
    assert volume["error"] == "" and volume["grids"] == {"density": "FLOAT", "vel": "VECTOR_FLOAT"}
    assert np.allclose(volume["voxel_size"], VOXEL, rtol=1e-6)
    # Blender bounds a volume by its leaf nodes: index corners of the 8^3 leaves holding active voxels
    on = np.argwhere(grid.density[0] > 0)
    index_lo, index_hi = on.min(0) // LEAF * LEAF, on.max(0) // LEAF * LEAF + LEAF - 1
    corners = [o + (np.array(c) + 0.5) * VOXEL for o, c in zip(ORIGIN, np.stack([index_lo, index_hi], 1))]  # per axis
    box = np.array(np.meshgrid(*corners, indexing="ij")).reshape(3, -1).T  # the 8 corners, y up
    z_up = box @ Y_UP_TO_Z_UP[:3, :3].T
    assert np.allclose(volume["bbox_world"], [z_up.min(0), z_up.max(0)], atol=1e-5)
    assert len(report["silhouette_iou"]) == 3 and min(report["silhouette_iou"].values()) >= 0.75
    assert preview.shape == (3 * HEIGHT * 2, 3 * WIDTH * 2, 3) and np.isfinite(preview).all()
    # the saved scene, opened again by Blender, finds its sequences through the paths relative to the .blend
    reopen = (
        "import bpy; [print('GRIDS', o.name, o.data.filepath, o.data.grids.load(), o.data.grids.error_message or 'ok') "
        "for o in bpy.data.objects if o.type == 'VOLUME']"
    )
    run = subprocess.run(
        [find_blender(), "-b", str(tmp_path / "blender" / "scene.blend"), "--python-expr", reopen],
        capture_output=True,
        text=True,
    )
    loaded = sorted(line.split()[1:] for line in run.stdout.splitlines() if line.startswith("GRIDS "))
    assert loaded == [
        ["reconstruction", "//../vdb/density.0001.vdb", "True", "ok"],
        ["wind", "//../vdb_sim/density.0001.vdb", "True", "ok"],
    ], run.stdout + run.stderr
