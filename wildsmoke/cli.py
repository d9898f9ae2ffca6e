"""The ``wildsmoke`` command: ``wildsmoke inspect FILE`` summarises a stage output."""

import argparse
import itertools
import json
import math
import sys
import zipfile
import zlib
from collections.abc import Iterator
from pathlib import Path

import h5py
import numpy as np

from wildsmoke.io.png import PROVENANCE_KEY, read_png_text

STATS_BLOCK_BYTES = 8 << 20  # datasets are summarised this many bytes at a time: inspect's memory stays near
#                              1.5x this (the block and its NaN masks) however large the file, as a 400 MB frames.h5
EXPECTED = {  # what inspect reads, by suffix: the "(expected ...)" of its error messages
    ".h5": "an HDF5 file as wildsmoke writes it",
    ".png": "a PNG image",
    ".json": "a JSON object, as metrics.json",
    ".done": "a JSON object, as export.done",
    ".pt": "a torch.save zip archive of a dict with state_dict and provenance",
    ".vdb": "an OpenVDB file, format 222-224, of float or vec3s grids",
    ".ply": "a binary little-endian PLY of 3D Gaussian splats",
}
ZIP_ERRORS = (  # what zipfile raises on a damaged archive (found by flipping bytes of a torch.save file)
    zipfile.BadZipFile,  # its own: no central directory, a bad header
    EOFError,  # a member cut short
    zlib.error,  # bad deflate data
    OSError,  # a seek before byte 0
    NotImplementedError,  # an unknown compression method
    RuntimeError,  # a set "encrypted" flag
)


def _object(value, where: str, *keys: str) -> dict:
    """``value`` if it is a dict (a JSON object) holding ``keys``; else a ValueError saying what ``where`` is."""
    if not isinstance(value, dict):
        raise ValueError(f"{where} is of type {type(value).__name__}, not a dict")
    if missing := [key for key in keys if key not in value]:
        raise ValueError(f"{where} lacks {', '.join(missing)}")
    return value


def _provenance_lines(provenance) -> list[str]:
    provenance = _object(provenance, "provenance")
    lines = [f"stage: {provenance.get('stage')}", f"wildsmoke version: {provenance.get('wildsmoke_version')}"]
    lines.append("params: " + json.dumps(provenance.get("params", {}), sort_keys=True, default=str))
    for name, entry in _object(provenance.get("inputs", {}), "provenance inputs").items():
        entry = _object(entry, f"provenance input {name}", "path", "sha256")
        lines.append(f"input {name}: {entry['path']} sha256 {str(entry['sha256'])[:16]}")
    return lines


def _blocks(dataset: h5py.Dataset) -> Iterator[tuple[slice, ...]]:
    """Slices tiling ``dataset`` in blocks of whole HDF5 chunks, of at most STATS_BLOCK_BYTES (or one chunk, if larger).

    Axis 0 is cut first (to a multiple of the chunk's extent), then axis 1 if one chunk's extent along
    axis 0 is still too large, and so on (a contiguous dataset's "chunk" is one element); as blocks hold
    whole chunks, each chunk is decompressed once.
    """
    shape, unit = dataset.shape, dataset.chunks or (1,) * dataset.ndim
    block = list(shape)
    for axis in range(dataset.ndim):
        per_index = dataset.dtype.itemsize * math.prod(block[:axis]) * math.prod(block[axis + 1 :])
        if per_index * block[axis] <= STATS_BLOCK_BYTES:
            break
        block[axis] = min(shape[axis], max(unit[axis], STATS_BLOCK_BYTES // per_index // unit[axis] * unit[axis]))
    for start in itertools.product(*(range(0, n, b) for n, b in zip(shape, block))):
        yield tuple(slice(s, min(s + b, n)) for s, b, n in zip(start, block, shape))


def _block_stats(block: np.ndarray) -> tuple:
    """(min, max, float64 sum, count) of the non-NaN values of ``block`` (any shape), then its count of NaN and ±inf."""
    nan = np.isnan(block)
    count = block.size - int(np.count_nonzero(nan))
    nonfinite = block.size - int(np.count_nonzero(np.isfinite(block)))
    if not count:
        return np.nan, np.nan, 0.0, 0, nonfinite
    return np.nanmin(block), np.nanmax(block), float(np.sum(block, where=~nan, dtype=np.float64)), count, nonfinite


def _stats(dataset: h5py.Dataset) -> str:
    """' min .. max .. mean ..' of a numeric dataset, NaN left out as by np.nanmin/nanmax/nanmean, then
    ' non-finite N' if any value is NaN or infinite; read block by block (_blocks). '' if not numeric or empty."""
    if not dataset.size or not (np.issubdtype(dataset.dtype, np.integer) or np.issubdtype(dataset.dtype, np.floating)):
        return ""
    low, high, total, count, nonfinite = zip(*(_block_stats(dataset[box]) for box in _blocks(dataset)))
    kept = sum(count)
    mean = sum(total) / kept if kept else np.nan
    text = f" min {np.fmin.reduce(low):.4g} max {np.fmax.reduce(high):.4g} mean {mean:.4g}"
    return text + (f" non-finite {sum(nonfinite)}" if sum(nonfinite) else "")


def _h5_lines(path: Path) -> tuple[list[str], dict | None]:
    lines, provenance = [], None
    try:
        with h5py.File(path, "r") as f:
            for key, value in f.attrs.items():
                if key == "provenance":
                    try:
                        provenance = json.loads(value)
                    except (TypeError, json.JSONDecodeError) as error:
                        raise ValueError(f"{path}: attribute provenance is not JSON text ({error})") from error
                else:
                    lines.append(f"attribute {key}: {np.asarray(value).tolist()}")

            datasets = []

            def collect(name, item):  # only collects: h5py's RuntimeError below is then the file's, not ours
                if isinstance(item, h5py.Dataset):
                    datasets.append((name, item))

            try:
                f.visititems(collect)
            except RuntimeError as error:  # h5py's error for a damaged object header or B-tree met on the way
                raise ValueError(f"{path}: damaged HDF5 structure: {error}") from error
            for name, item in datasets:
                extra = "".join(f" {k}={v}" for k, v in item.attrs.items())
                lines.append(f"dataset {name}: {item.dtype} {item.shape}{_stats(item)}{extra}")
            is_asset = all(group in f for group in ("cameras", "visual", "physical", "grid"))
        if is_asset:
            from wildsmoke.io.asset import summary

            lines = summary(path) + lines
    except OSError as error:  # h5py's error for a file that is not HDF5, is truncated, or has a damaged block
        raise ValueError(f"{path}: not a readable HDF5 file: {error}") from error
    return lines, provenance


def _png_lines(path: Path) -> tuple[list[str], dict | None]:
    text = read_png_text(path).get(PROVENANCE_KEY.decode())
    return [], (_json(text, f"{path}: tEXt provenance") if text else None)


def _json(text: str, where: str):
    """``text`` parsed as JSON; a ValueError naming ``where`` and the place of a syntax error."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as error:
        raise ValueError(f"{where}: not valid JSON: {error.msg} at line {error.lineno} column {error.colno}") from error


def _report_lines(path: Path) -> tuple[list[str], dict | None]:
    """A .json (metrics) or .done (stage report) file."""
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as error:
        raise ValueError(f"{path}: byte {error.start} is not UTF-8 text") from error
    content = _object(_json(text, str(path)), "the top level")
    lines = [f"{k}: {v}" for k, v in sorted(_object(content.get("metrics", {}), "metrics").items())]
    for name, v in _object(content.get("vdb", {}), "vdb").items():
        v = _object(v, f"vdb {name}", "files", "first", "max_value_error")
        lines.append(
            f"vdb {name}: {v['files']} files from {v['first']}, read back with largest value error {v['max_value_error']}"
        )
    if "ply" in content:
        ply = _object(content["ply"], "ply", "files", "first")
        lines.append(f"ply: {ply['files']} files from {ply['first']}")
    return lines, content.get("provenance")


def _vdb_lines(path: Path) -> tuple[list[str], dict | None]:
    from wildsmoke.io.vdb import read_vdb

    lines = []
    for name, grid in read_vdb(path).items():
        lines.append(
            f"grid {name} ({grid.value_type}): {int(grid.active.sum()) if grid.values.size else 0} active voxels "
            f"from index {grid.index_min.tolist()}, voxel size {grid.voxel_size.tolist()}, "
            f"translation {np.round(grid.translation, 6).tolist()}, metadata "
            f"{ {k: v for k, v in grid.metadata.items() if isinstance(v, str)} }"
        )
    return lines, None


def _ply_lines(path: Path) -> tuple[list[str], dict | None]:
    from wildsmoke.io.ply import read_splat_ply

    return [f"splats: {len(read_splat_ply(path)['positions'])} (3D Gaussian splatting layout)"], None


def _pt_lines(path: Path) -> tuple[list[str], dict | None]:
    import torch

    from wildsmoke.io.checkpoint import read_torch_checkpoint

    with path.open("rb") as file:  # torch.save writes zip archives (since torch 1.6); torch.load checks no CRC
        try:
            with zipfile.ZipFile(file) as archive:
                damaged = archive.testzip()
        except ZIP_ERRORS as error:
            raise ValueError(
                f"{path}: not a readable zip archive, as torch.save writes ({error or type(error).__name__})"
            ) from error
    if damaged is not None:
        raise ValueError(f"{path}: corrupt: archive member {damaged!r} fails its CRC")
    content = _object(read_torch_checkpoint(path), "the checkpoint")
    state = _object(content.get("state_dict", {}), "state_dict")
    if not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise ValueError(f"{path}: state_dict holds values other than tensors")
    lines = [f"tensors: {len(state)}, parameters: {sum(v.numel() for v in state.values())}"]
    return lines, content.get("provenance")


READERS = {
    ".h5": _h5_lines,
    ".png": _png_lines,
    ".json": _report_lines,
    ".done": _report_lines,
    ".pt": _pt_lines,
    ".vdb": _vdb_lines,
    ".ply": _ply_lines,
}


def inspect(path: Path) -> str:
    """A human-readable summary of a results file (h5, png, json, done, pt, vdb or ply) and its provenance.

    Raises ValueError, one line naming ``path``, when the file is missing, unreadable, or not what its suffix says.
    """
    if not path.exists():
        raise ValueError(f"{path}: no such file")
    suffix = path.suffix.lower()
    if suffix not in READERS:
        raise ValueError(f"{path}: unknown type {suffix!r}, expected .h5, .png, .json, .done, .pt, .vdb or .ply")
    if not path.is_file():
        raise ValueError(f"{path}: not a file (expected {EXPECTED[suffix]})")
    try:
        lines, provenance = READERS[suffix](path)
        head = _provenance_lines(provenance) if provenance else ["provenance: none"]
    except ValueError as error:
        message = " ".join(str(error).splitlines())
        message = message if message.startswith(f"{path}: ") else f"{path}: {message}"
        raise ValueError(f"{message} (expected {EXPECTED[suffix]})") from error
    except OSError as error:  # the file is there but cannot be read: permissions, I/O error
        raise ValueError(f"{path}: cannot be read: {error.strerror or error}") from error
    return "\n".join([f"{path}"] + head + lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="wildsmoke", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)
    inspect_parser = commands.add_parser("inspect", help="summarise a results file and its provenance")
    inspect_parser.add_argument("file", type=Path)
    args = parser.parse_args(argv)
    try:
        print(inspect(args.file))
    except ValueError as error:
        print(f"wildsmoke: error: {error}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
