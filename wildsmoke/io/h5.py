"""HDF5 outputs: datasets with units and shapes in attributes, provenance at the root."""

import contextlib
import json
import os
from pathlib import Path

import h5py
import numpy as np

from wildsmoke.io.atomic import atomic_path
from wildsmoke.io.formats import KINDS, check_dataset, dataset_format
from wildsmoke.io.provenance import dumps

COMPRESSION = "gzip"


def write_h5(
    path: str | os.PathLike,
    datasets: dict[str, np.ndarray],
    provenance: dict,
    attrs: dict | None = None,
    kind: str | None = None,
) -> None:
    """Write ``datasets`` to ``path`` atomically; ``attrs`` go on the root, beside ``provenance``.

    Each dataset gets its ``units`` and ``shape`` attributes from ``wildsmoke/io/formats.py``,
    for a file of ``kind`` (default: the file's name). A stage output (a kind listed there) may
    hold only declared datasets: an undeclared one raises ValueError before anything is written.
    """
    kind = kind or Path(path).name
    formats = {name: dataset_format(path, name, kind) for name in datasets}
    undeclared = [name for name, found in formats.items() if found is None]
    if kind in KINDS and undeclared:
        raise ValueError(f"{path}: datasets {undeclared} of {kind} are not declared in wildsmoke/io/formats.py")
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            for name, data in datasets.items():
                data = np.asarray(data)
                ds = f.create_dataset(name, data=data, compression=COMPRESSION if data.size > 1 else None)
                if formats[name] is not None:
                    ds.attrs.update(formats[name].attributes())
            for key, value in (attrs or {}).items():
                f.attrs[key] = value
            f.attrs["provenance"] = dumps(provenance)


@contextlib.contextmanager
def open_h5(path: str | os.PathLike):
    """``h5py.File(path, "r")``; an unreadable file (missing, truncated, corrupt) raises ValueError naming it."""
    try:
        with h5py.File(path, "r") as f:
            yield f
    except OSError as error:
        raise ValueError(
            f"{path}: not a readable HDF5 file ({str(error).strip()}); rebuild it: delete it, or rerun "
            "the rule that makes it with --forcerun RULE"
        ) from None


def read_h5(path: str | os.PathLike, *names: str) -> tuple:
    """Read the named datasets of ``path`` (a clear error names a missing one or an unreadable file)."""
    with open_h5(path) as f:
        missing = [n for n in names if n not in f]
        if missing:
            raise ValueError(f"{path}: missing dataset(s) {missing}; has {sorted(f.keys())}")
        return tuple(check_dataset(path, n, f[n][()]) for n in names)


def row_offsets(counts) -> np.ndarray:
    """(T+1,) int64 offsets of per-frame rows stored concatenated: frame t holds rows offsets[t]:offsets[t+1]."""
    return np.concatenate([[0], np.cumsum(counts, dtype=np.int64)]).astype(np.int64)


def split_rows(values: np.ndarray, offsets: np.ndarray) -> list[np.ndarray]:
    """Concatenated rows (P,...) and their ``row_offsets`` (T+1,) -> T arrays, frame by frame."""
    return [values[offsets[t] : offsets[t + 1]] for t in range(len(offsets) - 1)]


def read_points(path: str | os.PathLike) -> tuple[np.ndarray, list[np.ndarray] | None]:
    """A ``points.h5``'s ``points`` (N,3) and, where the cameras backend measured them, each frame's own (P_t,3), else None."""
    (points,) = read_h5(path, "points")
    if "frame_points" not in dataset_names(path):
        return points, None
    surface, offsets = read_h5(path, "frame_points", "frame_offsets")
    return points, split_rows(surface, offsets)


def dataset_names(path: str | os.PathLike) -> set[str]:
    """Names of the root datasets of ``path`` (to read the optional ones that are there)."""
    with open_h5(path) as f:
        return set(f.keys())


def read_attrs(path: str | os.PathLike) -> dict:
    """Root attributes of ``path``, with ``provenance`` decoded from JSON."""
    with open_h5(path) as f:
        attrs = {k: (v.item() if isinstance(v, np.generic) else v) for k, v in f.attrs.items()}
    if "provenance" in attrs:
        attrs["provenance"] = json.loads(attrs["provenance"])
    return attrs


def read_depth_cameras(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """``(c2w, K, depth)`` of a ``cameras.h5`` whose backend measured a per-pixel depth, else None."""
    if "depth" not in dataset_names(path):
        return None
    return read_h5(path, "c2w", "K", "depth")
