"""Whether an earlier stage's output can still be read, checked before a job that reads it is started.

A result truncated or corrupted after a good run (a full disk, a copy cut short, a bad sector)
must stop the workflow with one line naming the file, before Snakemake deletes the outputs of
the job that would read it. Each version of a file (its size and modification time) is read
through once, every chunk decoded (HDF5's deflate filter checks each chunk's Adler-32), and
remembered in a small JSON record, so later runs pay only a ``stat``.
"""

import contextlib
import json
import os
from pathlib import Path

import numpy as np

from wildsmoke.io.atomic import atomic_path

READ_SLAB_BYTES = 32 * 2**20  # bytes a dataset is read through at a time: memory stays bounded on a long clip


def h5_problem(path: str | os.PathLike) -> str | None:
    """What makes ``path`` unreadable as HDF5 (it opens, every attribute and every dataset's data decode), or None."""
    import h5py

    datasets = []
    try:
        with h5py.File(path, "r") as f:
            f.visititems(lambda name, item: datasets.append(name) if isinstance(item, h5py.Dataset) else None)
            dict(f.attrs.items())
            for name in datasets:
                _read_through(f[name])
    except (OSError, RuntimeError, KeyError, ValueError, TypeError) as error:
        where = f" (dataset {datasets[-1]!r})" if datasets else ""
        return f"not a readable HDF5 file{where}: {str(error).strip() or type(error).__name__}"
    return None


def _read_through(dataset) -> None:
    """Decode every element of an h5py dataset, a chunk or a slab of at most READ_SLAB_BYTES at a time."""
    dict(dataset.attrs.items())
    if dataset.shape is None or dataset.size == 0:
        return
    if dataset.chunks is not None:
        for block in dataset.iter_chunks():
            dataset[block]
        return
    if dataset.ndim == 0:
        dataset[()]
        return
    row_bytes = max(1, dataset.dtype.itemsize * int(np.prod(dataset.shape[1:], dtype=np.int64)))
    step = max(1, READ_SLAB_BYTES // row_bytes)
    for first in range(0, dataset.shape[0], step):
        dataset[first : first + step]


def png_problem(path: str | os.PathLike) -> str | None:
    """What makes ``path`` unreadable as an image, or None."""
    import cv2

    if cv2.imread(str(path), cv2.IMREAD_UNCHANGED) is None:
        return "not a readable PNG image"
    return None


CHECKERS = {".h5": h5_problem, ".png": png_problem}


class ReadCheck:
    """Problems of results files, each version (size, mtime) read through once and remembered in ``record`` (JSON)."""

    def __init__(self, record: str | os.PathLike):
        self.record = Path(record)
        self.readable = {}
        with contextlib.suppress(OSError, ValueError):
            self.readable = dict(json.loads(self.record.read_text()))

    def problem(self, path: str | os.PathLike) -> str | None:
        """Why ``path`` cannot be read, or None (also for a missing file, or a kind that is not checked)."""
        path = Path(path)
        checker = CHECKERS.get(path.suffix.lower())
        if checker is None or not path.is_file():
            return None
        stat = path.stat()
        version = [stat.st_size, stat.st_mtime_ns]
        key = str(path.resolve())
        if self.readable.get(key) == version:
            return None
        problem = "an empty file" if stat.st_size == 0 else checker(path)
        if problem is None:
            self.readable[key] = version
            with atomic_path(self.record) as tmp:
                tmp.write_text(json.dumps(self.readable, indent=0))
        return problem
