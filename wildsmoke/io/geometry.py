"""geometry.h5, the geometry stage's output: DUSt3R's cameras, depth and pointmaps read once (formats in io/formats.py).

Datasets c2w, K, depth, pts3d, conf; root attrs width, height, conf_threshold, notes, provenance.
The masks stage reads the cameras and depth (:func:`read_geometry_depth`), the cameras stage all
of it (:func:`read_geometry`).
"""

import json
import os

import numpy as np

from wildsmoke.cameras.pointmaps import Geometry
from wildsmoke.io.h5 import read_attrs, read_h5, write_h5

GEOMETRY_DATASETS = ("c2w", "K", "depth", "pts3d", "conf")


def write_geometry(path: str | os.PathLike, geometry: Geometry, provenance: dict) -> None:
    """Write ``geometry`` to ``path`` atomically; the pointmap and confidence keep their dtype."""
    write_h5(
        path,
        {name: getattr(geometry, name) for name in GEOMETRY_DATASETS},
        provenance,
        attrs={
            "width": geometry.width,
            "height": geometry.height,
            "conf_threshold": geometry.conf_threshold,
            "notes": json.dumps(list(geometry.notes)),
            "backend": "dust3r",
        },
        kind="geometry.h5",
    )


def read_geometry(path: str | os.PathLike) -> Geometry:
    """The :class:`Geometry` that ``path`` holds (each dataset checked against its format)."""
    attrs = read_attrs(path)
    missing = [k for k in ("width", "height", "conf_threshold") if k not in attrs]
    if missing:
        raise ValueError(f"{path}: missing attributes {missing}; rebuild it with --forcerun geometry")
    arrays = dict(zip(GEOMETRY_DATASETS, read_h5(path, *GEOMETRY_DATASETS)))
    return Geometry(
        **arrays,
        conf_threshold=float(attrs["conf_threshold"]),
        width=int(attrs["width"]),
        height=int(attrs["height"]),
        notes=tuple(json.loads(attrs.get("notes", "[]"))),
    )


def read_geometry_depth(path: str | os.PathLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(c2w (T,4,4), K (T,3,3), depth (T,H,W))`` of ``path``, without the pointmaps."""
    return read_h5(path, "c2w", "K", "depth")
