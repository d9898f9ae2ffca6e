"""OpenVDB sequences: write_vdb_sequence read back by our reader and by libopenvdb, and the reader on files
libopenvdb writes.

The checks against libopenvdb run Debian's OpenVDB binding under the system interpreter
(``apt-get install python3-openvdb``; .ci/run installs it): marked ``interop``, they fail, never
skip, without it. The product itself never needs it.
"""

import json
import struct
import subprocess
import zlib

import numpy as np
import pytest

from wildsmoke.io.vdb import (
    COMPRESS_ACTIVE_MASK,
    COMPRESS_ZIP,
    NO_MASK_OR_INACTIVE_VALS,
    _Stream,
    _Tree,
    read_vdb,
    verify_vdb_sequence,
    write_vdb_sequence,
)

SYSTEM_PYTHON = "/usr/bin/python3"  # Debian's, with python3-openvdb
SHAPE = (12, 10, 9)
ORIGIN = np.array([-0.3, 0.1, 0.25])
VOXEL = 0.05


def _fields(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(3,12,10,9) density: a sparse random blob, an all-zero frame, a blob in the far corner; velocity on it."""
    rng = np.random.default_rng(seed)
    density = np.zeros((3, *SHAPE), np.float32)
    density[0, 2:7, 3:8, 1:5] = rng.uniform(0.1, 1.0, (5, 5, 4)) * (rng.uniform(size=(5, 5, 4)) < 0.6)
    density[0, 11, 0, 8] = 0.5
    density[2, 8:, 6:, 5:] = rng.uniform(0.1, 1.0, (4, 4, 4))
    velocity = rng.standard_normal((3, *SHAPE, 3)).astype(np.float32) * (density > 0)[..., None]
    return density, velocity


def _full(grid, shape: tuple) -> np.ndarray:
    """A read grid's dense values placed back on the whole (X,Y,Z) array (zero outside its active box)."""
    full = np.zeros(shape + grid.values.shape[3:], np.float32)
    lo = grid.index_min
    assert np.all(lo >= 0) and np.all(lo + grid.active.shape <= np.array(shape))
    full[tuple(slice(a, a + n) for a, n in zip(lo, grid.active.shape))] = grid.values
    return full


def test_round_trip_of_a_sparse_and_an_empty_frame(tmp_path):
    density, velocity = _fields()
    paths = write_vdb_sequence(tmp_path / "vdb", density, velocity, ORIGIN, VOXEL)
    assert [p.name for p in paths] == ["density.0001.vdb", "density.0002.vdb", "density.0003.vdb"]
    assert sorted(p.name for p in (tmp_path / "vdb").iterdir()) == [p.name for p in paths]  # no temporaries left
    for t, path in enumerate(paths):
        grids = read_vdb(path)
        assert set(grids) == {"density", "vel"}
        for name, value_type, field in (("density", "float", density[t]), ("vel", "vec3s", velocity[t])):
            grid = grids[name]
            assert grid.name == name and grid.value_type == value_type
            assert np.allclose(grid.voxel_size, VOXEL) and np.allclose(grid.translation, ORIGIN + 0.5 * VOXEL)
            assert grid.metadata["up_axis"] == "y" and grid.metadata["units"]
            on = field != 0 if field.ndim == 3 else np.any(field != 0, axis=-1)
            assert grid.active.sum() == on.sum() == grid.metadata["file_voxel_count"]
            if on.any():
                assert np.array_equal(_full(grid, SHAPE), field)  # zip is lossless: float32 exactly
                assert np.array_equal(grid.index_min, np.argwhere(on).min(0))
            else:
                assert grid.values.size == 0
        assert grids["vel"].metadata["vector_type"] == "contravariant relative"
    # the world position of a voxel centre: origin + (index + 0.5) * voxel
    grid = read_vdb(paths[2])["density"]
    world = grid.translation + (grid.index_min + [1, 2, 3]) * grid.voxel_size
    assert np.allclose(world, ORIGIN + (np.array([8 + 1, 6 + 2, 5 + 3]) + 0.5) * VOXEL)
    assert grid.values[1, 2, 3] == density[2, 9, 8, 8]


def test_a_sequence_verified_against_what_was_written_reports_it_and_a_changed_frame_is_refused(tmp_path):
    density, velocity = _fields()
    paths = write_vdb_sequence(tmp_path / "vdb", density, velocity, ORIGIN, VOXEL)
    ticks = []
    report = verify_vdb_sequence(paths, density, velocity, ORIGIN, VOXEL, on_file=ticks.append)
    assert report == {
        "files": 3,
        "first": str(paths[0]),
        "voxel_size": VOXEL,
        "origin": ORIGIN.tolist(),
        "max_value_error": {"density": 0.0, "vel": 0.0},
    }
    assert ticks == [1, 1, 1]
    changed = density.copy()
    changed[2, 9, 8, 8] += 0.25
    with pytest.raises(ValueError, match="density.0003.vdb: grid density read back differs"):
        verify_vdb_sequence(paths, changed, velocity, ORIGIN, VOXEL)


@pytest.mark.interop
def test_reads_pyopenvdb_level_sets_half_floats_tiles_and_scale_maps(tmp_path):
    """Files our writer does not make: inactive values at -background (level set) or other than the
    background (every per-node mask code, 0-6, occurs), 16-bit values, active tiles, a ScaleMap."""
    code = """if True:
        import sys, numpy as np, pyopenvdb as vdb
        sphere = vdb.createLevelSetSphere(radius=3.0, center=(1, 2, 3), voxelSize=0.25, halfWidth=3.0)
        sphere.name, sphere.saveFloatAsHalf = "sphere", True
        box = vdb.FloatGrid()
        box.fill((-20, 0, 3), (20, 16, 9), 2.0)
        box.name = "box"
        box.transform = vdb.createLinearTransform([[1, 0, 0, 0], [0, 2, 0, 0], [0, 0, 3, 0], [0, 0, 0, 1]])
        odd = vdb.FloatGrid()  # four leaves, one active voxel each, inactive values not all the background
        odd.name, accessor = "odd", odd.getAccessor()
        for n, inactive in enumerate([(0.3,), (0.3, 0.7), (0.3, 0.7, 0.9)]):
            odd.fill((16 * n, 0, 0), (16 * n + 7, 7, 7), inactive[0], False)
            for m, value in enumerate(inactive[1:]):
                accessor.setValueOff((16 * n, 1, m), value)
            accessor.setValueOn((16 * n + 1, 2, 3), 1.0 + n)
        accessor.setValueOff((48, 1, 0), 0.3)
        accessor.setValueOn((49, 2, 3), 4.0)
        vdb.write(sys.argv[1] + "/other.vdb", grids=[sphere, box, odd])
        on = [(item["min"], item["value"]) for item in sphere.iterOnValues()]
        np.savez(sys.argv[1] + "/sphere.npz", ijk=np.array([ijk for ijk, _ in on]), value=np.array([v for _, v in on]))
    """
    subprocess.run([SYSTEM_PYTHON, "-I", "-c", code, str(tmp_path)], check=True)
    grids = read_vdb(tmp_path / "other.vdb")
    sphere, expected = grids["sphere"], np.load(tmp_path / "sphere.npz")
    assert sphere.metadata["class"] == "level set" and np.allclose(sphere.voxel_size, 0.25)
    assert sphere.active.sum() == len(expected["ijk"])
    local = tuple((expected["ijk"] - sphere.index_min).T)
    assert sphere.active[local].all()
    assert np.allclose(sphere.values[local], expected["value"], atol=1e-3 * np.abs(expected["value"]).max())
    box = grids["box"]
    assert np.array_equal(box.index_min, [-20, 0, 3]) and box.active.shape == (41, 17, 7) and box.active.all()
    assert np.all(box.values == 2.0) and np.allclose(box.voxel_size, [1, 2, 3])
    odd = grids["odd"]
    assert np.array_equal(odd.index_min, [1, 2, 3]) and odd.active.shape == (49, 1, 1)
    assert np.array_equal(np.flatnonzero(odd.active), [0, 16, 32, 48])
    assert np.array_equal(odd.values[odd.active], [1, 2, 3, 4]) and np.all(odd.values[~odd.active] == 0)


@pytest.mark.parametrize(
    "argument, change",
    [
        ("density", lambda d, v, o, s: (d[0], v, o, s)),
        ("density", lambda d, v, o, s: (np.where(d > 0.5, np.nan, d), v, o, s)),
        ("velocity", lambda d, v, o, s: (d, v[..., :2], o, s)),
        ("origin", lambda d, v, o, s: (d, v, o[:2], s)),
        ("voxel_size", lambda d, v, o, s: (d, v, o, float("nan"))),
        ("voxel_size", lambda d, v, o, s: (d, v, o, float("inf"))),
        ("voxel_size", lambda d, v, o, s: (d, v, o, 0.0)),
    ],
)
def test_bad_input_raises_value_error_naming_the_argument(tmp_path, argument, change):
    with pytest.raises(ValueError, match=f"^{argument}:"):
        write_vdb_sequence(tmp_path, *change(*_fields(), ORIGIN, VOXEL))


LIBOPENVDB_READER = """if True:
    import sys, json, numpy as np, pyopenvdb as vdb
    folder, shape = sys.argv[1], tuple(json.loads(sys.argv[2]))
    found = {}
    for path in sorted(__import__("glob").glob(folder + "/*.vdb")):
        grids, _ = vdb.readAll(path)
        for grid in grids:
            dense = np.zeros(shape + ((3,) if grid.valueTypeName == "vec3s" else ()), np.float32)
            grid.copyToArray(dense, ijk=(0, 0, 0))
            np.save(f"{path[:-4]}.{grid.name}.npy", dense)
            found[f"{path}:{grid.name}"] = {
                "type": grid.valueTypeName, "active": grid.activeVoxelCount(), "class": grid.gridClass,
                "vector_type": str(grid.vectorType), "voxel": list(grid.transform.voxelSize()),
                "centre0": list(grid.transform.indexToWorld((0, 0, 0))),
            }
    print(json.dumps(found))
"""


@pytest.mark.interop
def test_libopenvdb_reads_what_we_write_exactly(tmp_path):
    """A frame spanning two internal nodes (X = 140 > 128 voxels), a sparse one and an empty one, read by
    libopenvdb 10: grid types and classes, voxel size, voxel (0,0,0)'s centre and every value, bit for bit."""
    density, velocity = _fields()
    wide = np.zeros((3, 140, 10, 9), np.float32)
    wide[:, : SHAPE[0]] = density
    wide[0, 139, 9, 8] = 0.75  # the far corner, in a second internal node
    wide_velocity = np.zeros(wide.shape + (3,), np.float32)
    wide_velocity[:, : SHAPE[0]] = velocity
    wide_velocity[0, 139, 9, 8] = (1.0, -2.0, 0.5)
    paths = write_vdb_sequence(tmp_path, wide, wide_velocity, ORIGIN, VOXEL)
    run = subprocess.run(
        [SYSTEM_PYTHON, "-I", "-c", LIBOPENVDB_READER, str(tmp_path), json.dumps(wide.shape[1:])],
        capture_output=True,
        text=True,
    )
    assert run.returncode == 0, f"libopenvdb could not read our files (apt-get install python3-openvdb):\n{run.stderr}"
    found = json.loads(run.stdout)
    assert len(found) == 2 * len(paths)
    for t, path in enumerate(paths):
        for name, field, kind in (("density", wide[t], "float"), ("vel", wide_velocity[t], "vec3s")):
            grid = found[f"{path}:{name}"]
            on = field != 0 if field.ndim == 3 else np.any(field != 0, axis=-1)
            assert grid["type"] == kind and grid["active"] == on.sum()
            assert np.allclose(grid["voxel"], VOXEL) and np.allclose(grid["centre0"], ORIGIN + 0.5 * VOXEL)
            assert np.array_equal(np.load(tmp_path / f"{path.stem}.{name}.npy"), field)
        assert found[f"{path}:density"]["class"] == "fog volume"
        assert found[f"{path}:vel"]["vector_type"] == "contravariant relative"


def test_writes_atomically_and_leaves_no_temporary(tmp_path):
    density, velocity = _fields()
    write_vdb_sequence(tmp_path, density, velocity, ORIGIN, VOXEL)
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    with pytest.raises(ValueError, match="^velocity:"):
        write_vdb_sequence(tmp_path, density * 2, velocity[..., :2], ORIGIN, VOXEL)
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before  # refused input changes nothing


def test_zip_and_uncompressed_value_blocks(tmp_path):
    """Encodings neither our writer nor pyopenvdb (always Blosc) makes, by hand."""
    active = np.zeros(64, bool)
    active[[3, 10, 40]] = True
    values = np.zeros(64, np.float32)
    values[active] = [1.5, -2.0, 7.25]
    raw, zipped = values.tobytes(), zlib.compress(values.tobytes())
    sparse = values[active].tobytes()
    for compression, block in (
        (0, raw),
        (COMPRESS_ZIP, struct.pack("<q", len(zipped)) + zipped),
        (COMPRESS_ZIP | COMPRESS_ACTIVE_MASK, struct.pack("<q", -len(sparse)) + sparse),
    ):
        (tmp_path / "block").write_bytes(struct.pack("<b", NO_MASK_OR_INACTIVE_VALS) + block)
        tree = _Tree(_Stream(tmp_path / "block"), "g", compression, np.dtype("<f4"), np.dtype("<f4"), np.float32(0), [], [])
        assert np.array_equal(tree.values(64, active), values)


def test_reader_names_the_file_it_cannot_read(tmp_path):
    path = tmp_path / "not.vdb"
    path.write_bytes(b"ply\nformat binary_little_endian 1.0\n")
    with pytest.raises(ValueError, match="not.vdb: not an OpenVDB file"):
        read_vdb(path)
