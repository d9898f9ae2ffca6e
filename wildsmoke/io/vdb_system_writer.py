"""Standalone .vdb writer, run by ``wildsmoke.io.vdb`` under the system interpreter that has pyopenvdb.

Usage: ``python3 vdb_system_writer.py ARRAYS.npz``. The .npz holds density (S,X,Y,Z) float32,
velocity (S,X,Y,Z,3) float32, translation (3,) (world position of voxel (0,0,0)'s centre),
voxel_size (), paths (S,) (one output file a frame) and metadata, a JSON string
``{"density": {key: text}, "vel": {key: text}}``. Imports only the standard library, numpy and
pyopenvdb, never wildsmoke: Debian's pyopenvdb is built against Debian's numpy, not ours.
"""

import json
import os
import sys
import tempfile

import numpy as np

MISSING_BINDING_EXIT = 3  # exit status when pyopenvdb cannot be imported
ACTIVE_TOLERANCE = 0.0  # a voxel equal to the background (zero) within this is left inactive


def write_frames(pyopenvdb, arrays) -> None:
    """One .vdb a frame, each with grids ``density`` (FloatGrid) and ``vel`` (Vec3SGrid), written atomically."""
    voxel = float(arrays["voxel_size"])
    translation = tuple(float(v) for v in arrays["translation"])
    metadata = json.loads(str(arrays["metadata"]))
    for density, velocity, path in zip(arrays["density"], arrays["velocity"], arrays["paths"]):
        grids = []
        for name, kind, values in (("density", pyopenvdb.FloatGrid, density), ("vel", pyopenvdb.Vec3SGrid, velocity)):
            grid = kind()
            # array index (i, j, k) becomes voxel (i, j, k): index space starts at the array's corner
            tolerance = ACTIVE_TOLERANCE if values.ndim == 3 else (ACTIVE_TOLERANCE,) * 3  # vec3s grids want a vec3s
            grid.copyFromArray(np.ascontiguousarray(values, np.float32), ijk=(0, 0, 0), tolerance=tolerance)
            transform = pyopenvdb.createLinearTransform(voxelSize=voxel)
            transform.translate(translation)
            grid.transform = transform
            grid.name = name
            for key, value in metadata[name].items():
                grid[key] = value
            grids.append(grid)
        grids[1].vectorType = pyopenvdb.VectorType.CONTRAVARIANT_RELATIVE  # a velocity: scaled, never translated
        path = str(path)
        fd, tmp = tempfile.mkstemp(prefix=f".{os.path.basename(path)}.", suffix=".tmp", dir=os.path.dirname(path))
        os.close(fd)
        try:
            pyopenvdb.write(tmp, grids=grids)
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(tmp, 0o666 & ~umask)  # mkstemp's 0600 would hide results from other users
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise


def main(argv: list[str]) -> int:
    try:
        import pyopenvdb
    except ImportError as error:
        print(f"{sys.executable}: cannot import pyopenvdb ({error})", file=sys.stderr)
        return MISSING_BINDING_EXIT
    with np.load(argv[1]) as arrays:
        write_frames(pyopenvdb, arrays)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
