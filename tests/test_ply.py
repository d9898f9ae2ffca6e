"""Gaussian splat .ply (the 3DGS / INRIA layout): round trip, header, degenerate inputs."""

import numpy as np
import pytest

from wildsmoke.io.ply import PROPERTIES, SH_C0, read_splat_ply, write_splat_ply, write_splat_sequence


def _gaussians(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    q = rng.standard_normal((n, 4))
    return {
        "positions": rng.uniform(-1, 1, (n, 3)),
        "colors": rng.uniform(0, 1, n),
        "scales": rng.uniform(1e-3, 0.1, (n, 3)),
        "opacities": rng.uniform(0.01, 0.99, n),
        "rotations": q / np.linalg.norm(q, axis=1, keepdims=True),
    }


def test_round_trip_within_float32_tolerance(tmp_path):
    gaussians = _gaussians(50)
    write_splat_ply(tmp_path / "s.ply", **gaussians)
    back = read_splat_ply(tmp_path / "s.ply")
    for name, value in gaussians.items():
        assert back[name].shape == value.shape
        assert np.allclose(back[name], value, rtol=1e-5, atol=1e-6), name  # float32 storage, ~6e-8 relative


def test_a_sequence_is_one_file_a_frame_each_as_write_splat_ply_writes_it(tmp_path):
    frames = [_gaussians(5, seed=1), _gaussians(0), _gaussians(3, seed=2)]
    report = write_splat_sequence(tmp_path / "ply", frames)
    names = ["frame.0001.ply", "frame.0002.ply", "frame.0003.ply"]
    assert sorted(p.name for p in (tmp_path / "ply").iterdir()) == names
    assert report == {"files": 3, "first": str(tmp_path / "ply" / names[0]), "splats": [5, 0, 3]}
    write_splat_ply(tmp_path / "single.ply", **frames[2])
    assert (tmp_path / "ply" / names[2]).read_bytes() == (tmp_path / "single.ply").read_bytes()


def test_header_lists_exactly_the_standard_properties_in_order(tmp_path):
    write_splat_ply(tmp_path / "s.ply", **_gaussians(3))
    data = (tmp_path / "s.ply").read_bytes()
    header, body = data.split(b"end_header\n")
    lines = header.decode("ascii").splitlines()
    assert lines[:3] == ["ply", "format binary_little_endian 1.0", "element vertex 3"]
    assert lines[3:] == [f"property float {name}" for name in PROPERTIES]
    assert PROPERTIES == (
        "x",
        "y",
        "z",
        "nx",
        "ny",
        "nz",
        "f_dc_0",
        "f_dc_1",
        "f_dc_2",
        "opacity",
        "scale_0",
        "scale_1",
        "scale_2",
        "rot_0",
        "rot_1",
        "rot_2",
        "rot_3",
    )
    table = np.frombuffer(body, "<f4").reshape(3, len(PROPERTIES))
    assert np.all(table[:, 3:6] == 0)  # normals unused
    # a mid-grey Gaussian stores f_dc = 0 and opacity 0.5 a logit of 0 (known answers)
    write_splat_ply(tmp_path / "g.ply", np.zeros((1, 3)), [0.5], np.ones((1, 3)), [0.5], [[1, 0, 0, 0]])
    row = np.frombuffer((tmp_path / "g.ply").read_bytes().split(b"end_header\n")[1], "<f4")
    assert np.allclose(row[6:10], 0) and np.allclose(row[10:13], 0) and np.allclose(row[13:], [1, 0, 0, 0])
    assert np.isclose(SH_C0, 1 / (2 * np.sqrt(np.pi)))


def test_zero_quaternion_and_opacity_zero_or_one_give_finite_values(tmp_path):
    gaussians = _gaussians(4)
    gaussians["rotations"][0] = 0.0
    gaussians["rotations"][1] *= 3.0  # not unit: normalised on write
    gaussians["opacities"][:3] = [0.0, 1.0, 0.0]
    gaussians["scales"][2] = 0.0
    write_splat_ply(tmp_path / "s.ply", **gaussians)
    table = np.frombuffer((tmp_path / "s.ply").read_bytes().split(b"end_header\n")[1], "<f4")
    assert np.isfinite(table).all()
    back = read_splat_ply(tmp_path / "s.ply")
    assert np.allclose(back["rotations"][0], [1, 0, 0, 0])
    assert np.allclose(np.linalg.norm(back["rotations"], axis=1), 1)
    assert np.allclose(back["opacities"][:3], [0, 1, 0], atol=1e-5)
    assert np.all(back["scales"][2] < 1e-6)


def test_an_empty_frame_and_bad_shapes(tmp_path):
    write_splat_ply(tmp_path / "e.ply", np.zeros((0, 3)), np.zeros(0), np.zeros((0, 3)), np.zeros(0), np.zeros((0, 4)))
    assert read_splat_ply(tmp_path / "e.ply")["positions"].shape == (0, 3)
    gaussians = _gaussians(5)
    gaussians["scales"] = gaussians["scales"][:, :2]
    with pytest.raises(ValueError, match="^scales:"):
        write_splat_ply(tmp_path / "bad.ply", **gaussians)
    assert not (tmp_path / "bad.ply").exists()


def test_plyfile_reads_our_splats_as_the_3dgs_reference_loader_does(tmp_path):
    """Read with plyfile, as the INRIA code's GaussianModel.load_ply does (degree-0 SH: no f_rest_*), then activate."""
    from plyfile import PlyData

    gaussians = _gaussians(40, seed=3)
    write_splat_ply(tmp_path / "s.ply", **gaussians)
    ply = PlyData.read(str(tmp_path / "s.ply"))
    assert [e.name for e in ply.elements] == ["vertex"] and ply.elements[0].count == 40
    vertex = ply.elements[0]
    assert [p.name for p in vertex.properties] == list(PROPERTIES)
    assert all(vertex[name].dtype == np.float32 for name in PROPERTIES)
    assert not [p.name for p in vertex.properties if p.name.startswith("f_rest_")]  # 3 (0 + 1)^2 - 3 = 0 rest coefficients
    xyz = np.stack([vertex[n] for n in ("x", "y", "z")], axis=1)
    colour = 0.5 + SH_C0 * np.stack([vertex[f"f_dc_{i}"] for i in range(3)], axis=1)
    opacity = 1 / (1 + np.exp(-vertex["opacity"].astype(np.float64)))
    scale = np.exp(np.stack([vertex[f"scale_{i}"] for i in range(3)], axis=1))
    rotation = np.stack([vertex[f"rot_{i}"] for i in range(4)], axis=1)
    rotation = rotation / np.linalg.norm(rotation, axis=1, keepdims=True)
    assert np.allclose(xyz, gaussians["positions"], atol=1e-6)
    assert np.allclose(colour, gaussians["colors"][:, None], atol=1e-6)
    assert np.allclose(opacity, gaussians["opacities"], atol=1e-6)
    assert np.allclose(scale, gaussians["scales"], rtol=1e-5)
    assert np.allclose(np.abs((rotation * gaussians["rotations"]).sum(1)), 1.0, atol=1e-6)  # q and -q: one rotation
