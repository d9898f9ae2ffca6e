"""``wildsmoke inspect`` on bad files (one line on stderr, exit status 1, never a traceback) and on a large one
(statistics read block by block, in bounded memory)."""

import gc
import json
import struct
import tracemalloc
import zlib

import h5py
import numpy as np
import pytest
import torch

from wildsmoke.cli import EXPECTED, STATS_BLOCK_BYTES, main
from wildsmoke.io.h5 import write_h5
from wildsmoke.io.ply import write_splat_ply
from wildsmoke.io.png import write_png

PROVENANCE = {
    "stage": "demo",
    "params": {"k": 1},
    "wildsmoke_version": "0.1.0",
    "inputs": {"video": {"path": "v.mp4", "sha256": "ab" * 32}},
}


def _string(text: str) -> bytes:
    return struct.pack("<I", len(text)) + text.encode()


def _zipped(values: np.ndarray) -> bytes:
    packed = zlib.compress(values.astype("<f4").tobytes())
    return struct.pack("<q", len(packed)) + packed


def _bits(mask: np.ndarray) -> bytes:
    """A NodeMask: (n,) bool as n/8 bytes, little-endian bit order."""
    return np.packbits(mask, bitorder="little").tobytes()


def _tiny_vdb(voxels: dict) -> bytes:
    """An OpenVDB 224 file, zip-compressed, of one float grid ``density`` whose only leaf is at the origin,
    its active voxels ``voxels`` {(i, j, k): value}; made by hand, as pyopenvdb may be missing."""
    header = struct.pack("<qIIIB", 0x56444220, 224, 10, 0, 1) + b"0" * 36 + struct.pack("<Ii", 0, 1)
    entry = _string("density") + _string("Tree_float_5_4_3") + _string("")
    grid = struct.pack("<II", 0x1, 0) + _string("TranslationMap") + struct.pack("<3d", 0.5, 0.5, 0.5)
    grid += struct.pack("<ifII3i", 1, 0.0, 0, 1, 0, 0, 0)  # one buffer, background 0, no root tile, one child at 0
    for edge in (32, 16):  # the two internal nodes: first child only, no active tile, all values inactive
        children = np.zeros(edge**3, bool)
        children[0] = True
        grid += _bits(children) + _bits(np.zeros(edge**3, bool)) + b"\x00" + _zipped(np.zeros(edge**3))
    active, values = np.zeros(512, bool), np.zeros(512, np.float32)
    for (i, j, k), value in voxels.items():
        active[i * 64 + j * 8 + k], values[i * 64 + j * 8 + k] = True, value
    grid += _bits(active)
    blocks = _bits(active) + struct.pack("<b", 6) + _zipped(values)  # 6: all 512 values stored
    grid_pos = len(header) + len(entry) + 24
    offsets = struct.pack("<qqq", grid_pos, grid_pos + len(grid), grid_pos + len(grid) + len(blocks))
    return header + entry + offsets + grid + blocks


def _good_files(folder) -> dict:
    """One valid file of each kind inspect reads, by suffix."""
    write_h5(folder / "good.h5", {"x": np.arange(600, dtype=np.float32).reshape(20, 30)}, PROVENANCE, attrs={"fps": 24.0})
    write_png(folder / "good.png", np.linspace(0, 1, 16 * 16 * 3).reshape(16, 16, 3), PROVENANCE)
    (folder / "good.json").write_text(json.dumps({"metrics": {"psnr": 30.0}, "provenance": PROVENANCE}))
    (folder / "good.done").write_text(
        json.dumps(
            {
                "vdb": {"d": {"files": 2, "first": "a.vdb", "max_value_error": 0}},
                "ply": {"files": 1, "first": "b.ply"},
                "provenance": PROVENANCE,
            }
        )
    )
    torch.save({"state_dict": {"w": torch.arange(6.0)}, "provenance": PROVENANCE}, folder / "good.pt")
    (folder / "good.vdb").write_bytes(_tiny_vdb({(1, 2, 3): 0.5, (7, 7, 7): 2.0}))
    write_splat_ply(
        folder / "good.ply", np.zeros((3, 3)), np.full(3, 0.5), np.ones((3, 3)), np.full(3, 0.5), np.tile([1.0, 0, 0, 0], (3, 1))
    )
    return {path.suffix: path for path in folder.iterdir()}


def _flip(data: bytes, at: int) -> bytes:
    return data[:at] + bytes([data[at] ^ 0xFF]) + data[at + 1 :]


def _assert_one_line_error(path, capsys, what: str) -> None:
    assert main(["inspect", str(path)]) == 1
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and "Traceback" not in err, err
    assert err.startswith(f"wildsmoke: error: {path}: ") and what in err, err
    assert err.rstrip("\n").endswith(f"(expected {EXPECTED[path.suffix]})"), err


def test_good_files_of_every_kind_inspect(tmp_path, capsys):
    for suffix, path in _good_files(tmp_path).items():
        assert main(["inspect", str(path)]) == 0, suffix
    assert "grid density (float): 2 active voxels from index [1, 2, 3]" in capsys.readouterr().out


BAD_FILES = {  # name: (bytes from the good files, by suffix, what the message says)
    "text.h5": (
        lambda good: b"time,density\n0,1\n",
        "not a readable HDF5 file: Unable to synchronously open file (file signature not found)",
    ),
    "empty.h5": (lambda good: b"", "file signature not found"),
    "truncated.h5": (lambda good: good[".h5"][: len(good[".h5"]) // 2], "(truncated file: eof = "),
    "text.png": (lambda good: b"GIF89a, not a PNG", "not a PNG file (no PNG signature)"),
    "truncated.png": (lambda good: good[".png"][:-20], "truncated: chunk 'IDAT' at byte"),
    "corrupt.png": (lambda good: _flip(good[".png"], len(good[".png"]) - 30), "fails its CRC"),
    "bad.json": (
        lambda good: b'{"metrics": {"psnr": 30.0,}}',
        "not valid JSON: Expecting property name enclosed in double quotes at line 1 column 27",
    ),
    "list.json": (lambda good: b"[1, 2]", "the top level is of type list, not a dict"),
    "empty.json": (lambda good: b"", "not valid JSON: Expecting value at line 1 column 1"),
    "latin1.json": (lambda good: '{"metrics": "\xe9"}'.encode("latin-1"), "byte 13 is not UTF-8 text"),
    "metrics.json": (lambda good: b'{"metrics": [30.0]}', "metrics is of type list, not a dict"),
    "provenance.json": (
        lambda good: b'{"provenance": {"inputs": {"video": {"path": "v.mp4"}}}}',
        "provenance input video lacks sha256",
    ),
    "entry.done": (lambda good: b'{"vdb": {"density": {"files": 3}}}', "vdb density lacks first, max_value_error"),
    "text.pt": (lambda good: b"not a checkpoint\n", "not a readable zip archive, as torch.save writes (File is not a zip file)"),
    "truncated.pt": (lambda good: good[".pt"][: len(good[".pt"]) // 2], "not a readable zip archive"),
    "corrupt.pt": (
        lambda good: good[".pt"].replace(np.arange(6, dtype="<f4").tobytes()[8:12], b"\0\0\0\0"),
        "corrupt: archive member 'good/data/0' fails its CRC",
    ),
    "truncated.vdb": (lambda good: good[".vdb"][:-100], "truncated: "),
    "text.vdb": (lambda good: b"ply\nformat binary_little_endian 1.0\nend_header\n", "not an OpenVDB file (bad magic number)"),
    "corrupt.vdb": (lambda good: _flip(good[".vdb"], len(good[".vdb"]) - 10), "grid 'density': the zip block at offset"),
    "truncated.ply": (lambda good: good[".ply"][:-8], "196 bytes of data for 3 vertices of 17 floats"),
    "header.ply": (lambda good: good[".ply"][:100], "PLY header without 'end_header' (truncated?)"),
    "corrupt.ply": (lambda good: _flip(good[".ply"], 30), "header byte 30 is not ASCII"),
}


@pytest.mark.parametrize("name", BAD_FILES)
def test_bad_file_gives_one_line_naming_it_and_what_was_expected(tmp_path, capsys, name):
    good = {suffix: path.read_bytes() for suffix, path in _good_files(tmp_path).items()}
    make, what = BAD_FILES[name]
    path = tmp_path / name
    path.write_bytes(make(good))
    _assert_one_line_error(path, capsys, what)


def test_h5_with_a_provenance_attribute_that_is_not_json(tmp_path, capsys):
    path = tmp_path / "a.h5"
    with h5py.File(path, "w") as f:
        f.attrs["provenance"] = "{stage: demo"
    _assert_one_line_error(path, capsys, "attribute provenance is not JSON text")


def test_checkpoint_that_is_not_a_dict_of_tensors(tmp_path, capsys):
    torch.save([1, 2], tmp_path / "list.pt")
    _assert_one_line_error(tmp_path / "list.pt", capsys, "the checkpoint is of type list, not a dict")
    torch.save({"state_dict": {"w": [1.0]}}, tmp_path / "values.pt")
    _assert_one_line_error(tmp_path / "values.pt", capsys, "state_dict holds values other than tensors")


def test_every_truncation_of_every_kind_fails_in_one_line(tmp_path, capsys):
    """Cut each good file at 40 places: each prefix is refused in one line, whatever the reader (no traceback)."""
    for suffix, path in _good_files(tmp_path).items():
        data = path.read_bytes()
        cut = tmp_path / f"cut{suffix}"
        for end in np.linspace(0, len(data) - 1, 40).astype(int):
            cut.write_bytes(data[:end])
            assert main(["inspect", str(cut)]) == 1, (suffix, end)
            err = capsys.readouterr().err
            assert err.startswith(f"wildsmoke: error: {cut}: ") and err.count("\n") == 1, (suffix, end, err)


def test_statistics_of_a_large_dataset_are_read_in_bounded_memory(tmp_path, capsys):
    """64 MiB of float32 written as write_h5 writes (gzip, chunked): inspect's traced peak stays under a quarter
    of it, and the min/max/mean it prints are numpy's on the whole array (NaN left out), with the NaN count."""
    data = np.random.default_rng(0).standard_normal((64, 512, 512), dtype=np.float32)
    data[3, 5, :100] = np.nan
    size = data.nbytes
    assert size > 4 * STATS_BLOCK_BYTES  # several blocks, else this tests nothing
    expected = (
        f"dataset frames: float32 (64, 512, 512) min {np.nanmin(data):.4g} max {np.nanmax(data):.4g} "
        f"mean {np.nanmean(data, dtype=np.float64):.4g} non-finite 100 shape=(T, H, W, 3) units=RGB in [0, 1]"
    )
    write_h5(tmp_path / "frames.h5", {"frames": data}, PROVENANCE)
    del data
    gc.collect()
    tracemalloc.start()
    try:
        assert main(["inspect", str(tmp_path / "frames.h5")]) == 0
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert expected in capsys.readouterr().out.splitlines()
    assert peak < size / 4, f"peak {peak / 2**20:.1f} MiB for a {size / 2**20:.0f} MiB dataset"
