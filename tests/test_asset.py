"""Asset grids (density, velocity) and the asset.h5 format: writer, validator, inspect."""

import h5py
import numpy as np
import pytest

from wildsmoke.asset.grids import asset_grids, density_grid, grid_bounds, velocity_grid
from wildsmoke.cli import inspect
from wildsmoke.io.asset import read_cameras, read_frames_of, read_grid, read_simulation, validate_asset, write_asset
from wildsmoke.io.h5 import write_h5


def _frame(n, rng, scale=0.05):
    q = rng.standard_normal((n, 4)).astype(np.float32)
    return {
        "positions": rng.uniform(-0.3, 0.3, (n, 3)).astype(np.float32),
        "colors": rng.uniform(0, 1, n).astype(np.float32),
        "scales": np.full((n, 3), scale, np.float32),
        "opacities": rng.uniform(0.1, 0.9, n).astype(np.float32),
        "rotations": q / np.linalg.norm(q, axis=1, keepdims=True),
    }


def test_density_of_one_isotropic_gaussian_matches_the_formula():
    frame = {
        "positions": np.zeros((1, 3), np.float32),
        "scales": np.full((1, 3), 0.05, np.float32),
        "rotations": np.array([[1, 0, 0, 0]], np.float32),
        "opacities": np.array([0.5], np.float32),
    }
    origin, voxel, shape = grid_bounds([frame], 24)
    density = density_grid(frame, origin, voxel, shape)
    centres = origin + (np.stack(np.meshgrid(*[np.arange(s) for s in shape], indexing="ij"), -1) + 0.5) * voxel
    expected = 0.5 * np.exp(-0.5 * (centres**2).sum(-1) / 0.05**2)
    assert np.abs(density - expected).max() < 1e-5
    # the grid holds the particle's 3-sigma extent
    assert np.all(origin <= -3 * 0.05 + 1e-6) and np.all(origin + np.array(shape) * voxel >= 3 * 0.05 - 1e-6)


def test_zero_quaternion_and_tiny_scales_give_finite_density():
    rng = np.random.default_rng(0)
    frame = _frame(20, rng)
    frame["rotations"][:5] = 0.0
    frame["scales"][5:10] = 1e-9
    origin, voxel, shape = grid_bounds([frame], 16)
    assert np.isfinite(density_grid(frame, origin, voxel, shape)).all()


def test_velocity_is_the_particles_velocity_where_they_are_and_zero_in_empty_cells():
    rng = np.random.default_rng(1)
    positions = rng.uniform(-0.05, 0.05, (50, 3)).astype(np.float32)
    velocities = np.tile(np.array([[0.1, 0.2, -0.3]], np.float32), (50, 1))
    origin, voxel, shape = np.full(3, -1.0, np.float32), 0.05, (40, 40, 40)
    v = velocity_grid(positions, velocities, 0.02, origin, voxel, shape)
    assert np.allclose(v[20, 20, 20], [0.1, 0.2, -0.3], atol=1e-4)
    assert np.all(np.isfinite(v)) and np.abs(v[0, 0, 0]).max() == 0.0
    assert np.abs(v).max() <= 0.3 + 1e-5  # a normalised average never exceeds the particles' speeds


def test_grids_splatted_side_by_side_are_the_grids_of_one_at_a_time():
    rng = np.random.default_rng(2)
    frames = [_frame(300, rng) for _ in range(5)]
    positions = rng.uniform(-0.3, 0.3, (5, 40, 3)).astype(np.float32)
    velocities = rng.standard_normal((5, 40, 3)).astype(np.float32)
    calls = []
    one = asset_grids(frames, positions, velocities, 0.05, 20, calls.append)
    two = asset_grids(frames, positions, velocities, 0.05, 20, workers=2)
    assert calls == [1] * 5
    assert all(np.array_equal(a, b) for a, b in zip(one, two))
    assert one[0].shape[0] == 5 and one[0].max() > 0


def _write(path, frames_total=3, train=2, rng=None):
    rng = rng or np.random.default_rng(2)
    visual = [_frame(30, rng) for _ in range(frames_total)]
    physical = [
        {
            "positions": rng.uniform(-0.2, 0.2, (10, 3)).astype(np.float32),
            "velocities": rng.standard_normal((10, 3)).astype(np.float32),
        }
        for _ in range(frames_total)
    ]
    origin, voxel, shape = grid_bounds(visual, 12)
    grid = {
        "density": np.stack([density_grid(f, origin, voxel, shape) for f in visual]),
        "velocity": np.stack([velocity_grid(p["positions"], p["velocities"], 0.05, origin, voxel, shape) for p in physical]),
        "origin": origin,
        "voxel_size": voxel,
    }
    cameras = {
        "c2w": np.tile(np.eye(4), (frames_total, 1, 1)),
        "K": np.tile(np.eye(3), (frames_total, 1, 1)),
        "width": 32,
        "height": 32,
        "fps": 24.0,
    }
    write_asset(
        path,
        cameras,
        visual,
        physical,
        grid,
        {"train_frames": train, "future_frames": frames_total - train, "buoyancy": 0.5},
        {"stage": "asset"},
    )
    return visual


def test_written_asset_is_valid_round_trips_and_inspects(tmp_path):
    path = tmp_path / "asset.h5"
    visual = _write(path)
    assert validate_asset(path) == []
    back = read_frames_of(path, "visual")
    assert len(back) == 3 and np.array_equal(back[1]["positions"], visual[1]["positions"])
    text = inspect(path)
    assert "2 training + 1 future frames" in text and "valid asset" in text and "INVALID" not in text


def test_the_asset_readers_give_the_cameras_and_one_frame_or_all_of_the_grid(tmp_path):
    path = tmp_path / "asset.h5"
    _write(path, frames_total=3, train=2)
    cameras = read_cameras(path)
    assert cameras.c2w.shape == (3, 4, 4) and (cameras.width, cameras.height, cameras.fps, cameras.train_frames) == (
        32,
        32,
        24.0,
        2,
    )
    every = read_grid(path)
    last = read_grid(path, 1)
    assert every.density.ndim == 4 and np.array_equal(last.density, every.density[1])
    assert last.velocity.shape == every.density.shape[1:] + (3,) and last.voxel_size == every.voxel_size > 0


def test_the_asset_readers_refuse_a_file_that_is_not_an_asset(tmp_path):
    other = tmp_path / "frames.h5"
    write_h5(other, {"frames": np.zeros((1, 2, 2, 3), np.float32)}, {"stage": "test"})
    with pytest.raises(ValueError, match="frames.h5: not an asset"):
        read_cameras(other)
    with pytest.raises(ValueError, match="frames.h5: not an asset"):
        read_grid(other)


def test_a_simulation_reads_back_as_a_grid(tmp_path):
    path = tmp_path / "wind.h5"
    states = np.random.default_rng(0).random((3, 4, 5, 6)).astype(np.float32)
    attrs = {"origin": np.zeros(3, np.float32), "voxel_size": 0.1}
    write_h5(
        path,
        {"density": states, "velocity": np.zeros(states.shape + (3,), np.float32)},
        {"stage": "test"},
        attrs,
        "simulation.h5",
    )
    grid = read_simulation(path)
    assert np.array_equal(grid.density, states) and grid.velocity.shape == (3, 4, 5, 6, 3) and grid.voxel_size == 0.1


@pytest.mark.parametrize(
    "damage, message",
    [
        (lambda f: f["grid/density"].__setitem__((0, 0, 0, 0), np.nan), "/grid/density: holds NaN"),
        (lambda f: f.attrs.__delitem__("buoyancy"), "missing root attribute buoyancy"),
        (lambda f: f["visual/offsets"].attrs.__delitem__("units"), "/visual/offsets: no 'units' attribute"),
    ],
)
def test_validator_names_what_is_wrong(tmp_path, damage, message):
    path = tmp_path / "asset.h5"
    _write(path)
    with h5py.File(path, "r+") as f:
        damage(f)
    assert any(message in p for p in validate_asset(path)), validate_asset(path)


def test_inspect_of_an_asset_missing_an_attribute_says_invalid(tmp_path):
    path = tmp_path / "asset.h5"
    _write(path)
    with h5py.File(path, "r+") as f:
        del f.attrs["buoyancy"]  # the description reads it: it used to end in a KeyError traceback
    lines = inspect(path).splitlines()
    assert "INVALID: missing root attribute buoyancy" in lines and not any(line.startswith("asset:") for line in lines)
