"""Reading DUSt3R's exported npz (DESIGN.md).

Apart from :mod:`wildsmoke.io.scene` so that the masks and cameras stages, which read it, do not
import the particle code (their code digests, :mod:`wildsmoke.io.codehash`, would cover it).
"""

import os

import numpy as np

DUST3R_ARRAYS = ("poses", "focals", "pp", "pts3d", "conf")  # dust3r.npz (DESIGN.md)


def read_dust3r(path: str | os.PathLike, frames: int) -> dict[str, np.ndarray]:
    """The arrays of a dust3r.npz (DESIGN.md), cut to the clip's first ``frames`` frames; clear errors name the file."""
    with np.load(path) as npz:
        missing = [k for k in DUST3R_ARRAYS if k not in npz.files]
        if missing:
            raise ValueError(f"{path}: missing arrays {missing}; expected {list(DUST3R_ARRAYS)} (DESIGN.md)")
        arrays = {k: npz[k] for k in DUST3R_ARRAYS}
    if len(arrays["poses"]) < frames:
        raise ValueError(f"{path}: poses has {len(arrays['poses'])} frames, expected frames.total = {frames}")
    return {k: v[:frames] for k, v in arrays.items()}
