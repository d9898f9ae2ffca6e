"""Reading DUSt3R's exported npz (DESIGN.md).

Apart from :mod:`wildsmoke.io.scene` so that the geometry stage, the one stage that reads it, does
not import the particle code (its code digest, :mod:`wildsmoke.io.codehash`, would cover it).

:func:`read_dust3r` checks the whole file where it is first read, before any stage's costly
work: an archive of numeric arrays (never pickles), every array present with the shapes of
DESIGN.md, finite cameras, and pointmaps that are mostly finite. Pixels whose point or
confidence is not finite are dropped (their point becomes NaN and their confidence the lowest,
so no threshold keeps them); the fraction kept is logged and returned.
"""

import logging
import os
import zipfile
import zlib

import numpy as np

from wildsmoke.cameras.pointmaps import DUST3R_MIN_CONF
from wildsmoke.core.geometry import MIN_FOCAL_PX

DUST3R_ARRAYS = ("poses", "focals", "pp", "pts3d", "conf")  # dust3r.npz (DESIGN.md)

# Fewest finite pixels (fraction of the clip's frames) that pts3d and conf must each have.
# DUSt3R gives every pixel a point and a confidence: a non-finite value is a broken export, not
# a scene property. Below half the pixels the pointmap no longer describes the scene (the smoke
# and the background it is told from may be among the missing), so the file is refused
# rather than used for a small remainder; above it the missing pixels are dropped.
DUST3R_MIN_FINITE_FRACTION = 0.5

log = logging.getLogger(__name__)


class Dust3rArrays(dict):
    """The arrays of a dust3r.npz by name (pass them on with ``**``), and how much of it is used.

    ``finite``: {"pts3d": fraction, "conf": fraction} of the clip's pixels where each array is
    finite; ``valid_fraction``: the fraction where both are, the pixels that are used.
    """

    finite: dict[str, float]
    valid_fraction: float


EXPECTED = f"expected DUSt3R's export, an .npz archive of {', '.join(DUST3R_ARRAYS)} (DESIGN.md)"


def _open(path):
    """np.load of an .npz archive, or a ValueError naming the file and what it is instead."""
    if not os.path.isfile(path):
        raise ValueError(f"{path}: no such file; {EXPECTED}")
    size = os.path.getsize(path)
    if size == 0:
        raise ValueError(f"{path}: not an .npz archive (the file is empty, 0 bytes); {EXPECTED}")
    if not zipfile.is_zipfile(path):
        with open(path, "rb") as handle:
            head = handle.read(6)
        what = "an .npy array, not an archive" if head == b"\x93NUMPY" else "not a zip archive, or truncated"
        raise ValueError(f"{path}: not an .npz archive ({what}; {size} bytes); {EXPECTED}")
    try:
        npz = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error) as error:
        raise ValueError(f"{path}: not a readable .npz archive ({error}); {EXPECTED}") from None
    if not isinstance(npz, np.lib.npyio.NpzFile):
        raise ValueError(f"{path}: not an .npz archive; {EXPECTED}")
    return npz


def _read_arrays(path) -> dict[str, np.ndarray]:
    with _open(path) as npz:
        missing = [k for k in DUST3R_ARRAYS if k not in npz.files]
        if missing:
            raise ValueError(
                f"{path}: missing arrays {missing}; expected {list(DUST3R_ARRAYS)} (DESIGN.md), has {sorted(npz.files)}"
            )
        arrays = {}
        for k in DUST3R_ARRAYS:
            try:
                arrays[k] = npz[k]
            except ValueError as error:
                if "allow_pickle" in str(error):
                    raise ValueError(
                        f"{path}: array {k} holds Python objects (pickled data, not read); expected a numeric array"
                    ) from None
                raise ValueError(
                    f"{path}: cannot read array {k} ({error}); expected a numeric array as np.savez writes"
                ) from None
            except (OSError, EOFError, zipfile.BadZipFile, zlib.error) as error:
                raise ValueError(f"{path}: cannot read array {k} ({error}); the archive is damaged or truncated") from None
    for k, a in arrays.items():
        if not (np.issubdtype(a.dtype, np.integer) or np.issubdtype(a.dtype, np.floating)):
            raise ValueError(f"{path}: {k} has dtype {a.dtype}; expected a real numeric array (float or int)")
    return arrays


def _check_shapes(path, arrays: dict[str, np.ndarray], frames: int) -> None:
    poses = arrays["poses"]
    if poses.ndim != 3 or poses.shape[1:] != (4, 4):
        raise ValueError(f"{path}: poses has shape {poses.shape}; expected (N,4,4) camera-to-world matrices")
    n = len(poses)
    if n < frames:
        raise ValueError(f"{path}: poses has {n} frames, expected at least frames.total = {frames}")
    pts3d = arrays["pts3d"]
    if pts3d.ndim != 4 or pts3d.shape[0] != n or pts3d.shape[-1] != 3 or min(pts3d.shape[1:3]) < 1:
        raise ValueError(f"{path}: pts3d has shape {pts3d.shape}; expected (N,H,W,3) = ({n},H,W,3), N = {n} poses, H, W >= 1")
    h, w = pts3d.shape[1:3]
    for k, shapes, wanted in (
        ("focals", [(n,), (n, 1)], f"({n},) or ({n},1)"),
        ("pp", [(n, 2)], f"({n},2)"),
        ("conf", [(n, h, w)], f"({n},{h},{w}) like pts3d"),
    ):
        if arrays[k].shape not in shapes:
            raise ValueError(f"{path}: {k} has shape {arrays[k].shape}; expected {wanted} (N = {n} poses)")


def _first_bad(array: np.ndarray) -> int:
    """Frame index of the first non-finite value of ``array`` (T,...)."""
    return int(np.argmin(np.isfinite(array).reshape(len(array), -1).all(axis=1)))


def _check_cameras(path, arrays: dict[str, np.ndarray]) -> None:
    for k, what in (("poses", "camera-to-world matrices"), ("focals", "focal lengths in px"), ("pp", "principal points in px")):
        bad = ~np.isfinite(arrays[k])
        if bad.any():
            raise ValueError(
                f"{path}: {k} has {int(bad.sum())} NaN or inf values (first in frame "
                f"{_first_bad(arrays[k])}); expected finite {what}"
            )
    focals = arrays["focals"].reshape(-1)
    if np.any(focals <= MIN_FOCAL_PX):
        t = int(np.argmin(focals))
        raise ValueError(f"{path}: focals[{t}] = {float(focals[t]):.6g}; expected focal lengths > 0 px (at least {MIN_FOCAL_PX})")


def _check_pointmaps(path, arrays: dict[str, np.ndarray]) -> tuple[np.ndarray, dict[str, float]]:
    """Pixel validity (T,H,W) and the finite fraction of pts3d and conf; raises below the minimum."""
    finite_pts = np.isfinite(arrays["pts3d"]).all(axis=-1)
    finite_conf = np.isfinite(arrays["conf"])
    fractions = {"pts3d": float(finite_pts.mean()), "conf": float(finite_conf.mean())}
    for k, fraction in fractions.items():
        if fraction < DUST3R_MIN_FINITE_FRACTION:
            raise ValueError(
                f"{path}: {k} is finite at {fraction:.1%} of its pixels (frames 0-{len(finite_pts) - 1}); "
                f"expected at least {DUST3R_MIN_FINITE_FRACTION:.0%} (DUSt3R gives every pixel a "
                f"{'point' if k == 'pts3d' else 'confidence'}: the export is broken; save it again)"
            )
    low = finite_conf & (arrays["conf"] < DUST3R_MIN_CONF)
    if low.any():
        raise ValueError(
            f"{path}: conf has {int(low.sum())} values below {DUST3R_MIN_CONF:g} (min "
            f"{float(arrays['conf'][low].min()):.4g}); expected DUSt3R's raw confidence "
            f"scene.im_conf (>= {DUST3R_MIN_CONF:g}), not a normalised or log confidence"
        )
    return finite_pts & finite_conf, fractions


def read_dust3r(path: str | os.PathLike, frames: int) -> Dust3rArrays:
    """The arrays of a dust3r.npz (DESIGN.md), cut to the clip's first ``frames`` frames.

    Raises ValueError naming the file and the array for: a file that is not an .npz archive
    (empty, truncated, a text file, an .npy), pickled or non-numeric arrays, missing arrays,
    shapes other than poses (N,4,4), focals (N,) or (N,1), pp (N,2), pts3d (N,H,W,3),
    conf (N,H,W) with N >= ``frames``, non-finite poses / focals / pp, focals <= 0, finite
    confidences below 1, and pts3d or conf finite at fewer than DUST3R_MIN_FINITE_FRACTION of
    the clip's pixels. Above that, a pixel whose point or confidence is not finite is dropped:
    its point is NaN and its confidence DUST3R_MIN_CONF, which no confidence threshold keeps
    (:mod:`wildsmoke.cameras.pointmaps`). The fractions are logged and returned (attributes
    of the result, :class:`Dust3rArrays`).
    """
    arrays = _read_arrays(path)
    _check_shapes(path, arrays, frames)
    arrays = {k: v[:frames] for k, v in arrays.items()}
    _check_cameras(path, arrays)
    valid, fractions = _check_pointmaps(path, arrays)
    result = Dust3rArrays(arrays)
    result.finite = fractions
    result.valid_fraction = float(valid.mean())
    if result.valid_fraction < 1.0:
        pts_dtype = arrays["pts3d"].dtype if np.issubdtype(arrays["pts3d"].dtype, np.floating) else np.float32
        result["pts3d"] = np.where(valid[..., None], arrays["pts3d"], np.nan).astype(pts_dtype)
        result["conf"] = np.where(valid, arrays["conf"], DUST3R_MIN_CONF).astype(arrays["conf"].dtype)
        log.warning(
            "%s: pts3d finite at %.1f%%, conf at %.1f%% of the pixels: using the %.1f%% where both are "
            "(the rest count as not confident)",
            path,
            100 * fractions["pts3d"],
            100 * fractions["conf"],
            100 * result.valid_fraction,
        )
    else:
        log.info(
            "%s: %d frames, pointmaps %dx%d, every pixel finite", path, frames, arrays["pts3d"].shape[2], arrays["pts3d"].shape[1]
        )
    return result
