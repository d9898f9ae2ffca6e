"""cameras.h5 and points.h5, the cameras stage's outputs (formats in io/formats.py)."""

import json
import os

import numpy as np

from wildsmoke.io.h5 import row_offsets, write_h5

WORLD_UNIT = "mean distance from the camera centres to the smoke points' centroid"
# What measured cameras.h5's depth, by backend (its attribute ``depth_from``).
DEPTH_FROM = {"dust3r": "DUSt3R pointmaps", "builtin": "plane-sweep stereo (wildsmoke/cameras/stereo.py)"}


def write_cameras(cameras_path: str | os.PathLike, points_path: str | os.PathLike, cameras, provenance: dict) -> None:
    """Write a :class:`wildsmoke.cameras.model.Cameras` atomically: cameras (c2w, K, source_to_world
    and, where the backend measured it, depth) and points (points and, where measured, each frame's)."""
    arrays = {
        "c2w": cameras.c2w.astype(np.float64),
        "K": cameras.K.astype(np.float64),
        "source_to_world": cameras.source_to_world,
    }
    if cameras.depth is not None:
        arrays["depth"] = cameras.depth
    attrs = {
        "width": cameras.width,
        "height": cameras.height,
        "backend": cameras.backend,
        "notes": json.dumps(cameras.notes),
        "world_unit": WORLD_UNIT,
    }
    if cameras.depth is not None:
        attrs["depth_from"] = DEPTH_FROM[cameras.backend]
    write_h5(cameras_path, arrays, provenance, attrs=attrs)
    points = {"points": cameras.points.astype(np.float32)}
    if cameras.frame_points is not None:
        points["frame_points"] = np.concatenate(cameras.frame_points).astype(np.float32).reshape(-1, 3)
        points["frame_offsets"] = row_offsets([len(p) for p in cameras.frame_points])
    write_h5(points_path, points, provenance)
