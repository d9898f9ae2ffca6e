"""Reading a synthetic scene's ground truth, ``gt.npz`` (DESIGN.md "Formats"), checked.

One reader for every evaluation (evaluate, evaluate_cameras, evaluate_extraction,
evaluate_views, ablation): each names the arrays it needs; the reader refuses a file that is
not an npz of plain arrays, a missing array, and arrays of the wrong shape, dtype, length
or range, naming the file, the array and what was expected.
"""

import os
import zipfile
from pathlib import Path

import numpy as np

# name -> (dims after the time axis or the whole shape, "T" first where the array is per frame)
# '?' is any length; a number is that length.
GT_SHAPES = {
    "video": ("T", "H", "W", 3),
    "background": ("T", "H", "W", 3),
    "smoke_input": ("T", "H", "W"),
    "alpha_input": ("T", "H", "W"),
    "smoke_novel": ("T", "H", "W"),
    "alpha_novel": ("T", "H", "W"),
    "K": (3, 3),
    "c2w": ("T", 4, 4),
    "density": ("T", "?", "?", "?"),
    "grid_lo": (3,),
    "voxel": (),
    "sigma_scale": (),
}
UINT8_ARRAYS = ("video", "background")  # colour images, 0..255
UNIT_ARRAYS = ("smoke_input", "alpha_input", "smoke_novel", "alpha_novel")  # in [0, 1]
POSITIVE_SCALARS = ("voxel", "sigma_scale")
# float16 storage rounds 1.0 to within 1e-3; values this far outside [0, 1] are not rounding
UNIT_TOLERANCE = 1e-3


def _describe(spec: tuple) -> str:
    return "(" + ", ".join(str(d) for d in spec) + ")" if spec else "() (a scalar)"


def _check(path: Path, name: str, array: np.ndarray, frames: int | None, sizes: dict) -> None:
    spec = GT_SHAPES[name]
    if array.ndim != len(spec) or any(isinstance(d, int) and n != d for n, d in zip(array.shape, spec)):
        raise ValueError(f"{path}: {name} has shape {array.shape}, expected {_describe(spec)} (DESIGN.md)")
    for n, d in zip(array.shape, spec):
        if d in ("H", "W"):
            if sizes.setdefault(d, (n, name))[0] != n:
                other = sizes[d][1]
                raise ValueError(f"{path}: {name} has {d} = {n}, expected {sizes[d][0]} like {other}")
    if spec and spec[0] == "T" and frames is not None and len(array) < frames:
        raise ValueError(f"{path}: {name} has {len(array)} frames, expected at least frames.total = {frames}")
    if name in UINT8_ARRAYS:
        if array.dtype != np.uint8:
            raise ValueError(f"{path}: {name} is {array.dtype}, expected uint8 RGB (DESIGN.md)")
        return
    if not (np.issubdtype(array.dtype, np.floating) or np.issubdtype(array.dtype, np.integer)):
        raise ValueError(f"{path}: {name} is {array.dtype}, expected numbers (float)")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{path}: {name} holds {int(np.sum(~np.isfinite(array)))} NaN or inf values, expected finite")
    if name in UNIT_ARRAYS and array.size:
        low, high = float(array.min()), float(array.max())
        if low < -UNIT_TOLERANCE or high > 1.0 + UNIT_TOLERANCE:
            raise ValueError(f"{path}: {name} spans [{low:.4g}, {high:.4g}], expected values in [0, 1]")
    if name == "density" and array.size and float(array.min()) < 0.0:
        raise ValueError(f"{path}: density has values down to {float(array.min()):.4g}, expected >= 0")
    if name in POSITIVE_SCALARS and not float(array) > 0.0:
        raise ValueError(f"{path}: {name} = {float(array)!r}, expected > 0")


def read_gt(
    path: str | os.PathLike, names: tuple[str, ...], frames: int | None = None, purpose: str = "the evaluation"
) -> dict[str, np.ndarray]:
    """The arrays ``names`` of the ``gt.npz`` at ``path``, checked; per-frame ones cut to ``frames``.

    frames: frames.total, or None to take every frame. purpose: who needs the arrays, for the
    message naming the missing ones. Loaded with ``allow_pickle=False``.
    """
    unknown = [n for n in names if n not in GT_SHAPES]
    if unknown:
        raise ValueError(f"read_gt: unknown arrays {unknown}, expected some of {list(GT_SHAPES)}")
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: {'a folder' if path.exists() else 'no such file'}: expected a gt.npz")
    try:
        npz = np.load(path, allow_pickle=False)
    except (ValueError, OSError, EOFError, zipfile.BadZipFile) as error:
        raise ValueError(
            f"{path}: cannot read as an npz archive ({type(error).__name__}: "
            f"{str(error).splitlines()[0] if str(error) else ''}): expected gt.npz written by numpy.savez"
        ) from None
    if not isinstance(npz, np.lib.npyio.NpzFile):
        raise ValueError(
            f"{path}: holds a single array {getattr(npz, 'shape', '')}, expected an npz archive of named arrays (DESIGN.md)"
        )
    out, sizes = {}, {}
    with npz:
        missing = [n for n in names if n not in npz.files]
        if missing:
            raise ValueError(
                f"{path}: missing arrays {missing}: {purpose} needs {list(names)} (has {sorted(npz.files)}; format in DESIGN.md)"
            )
        for name in names:
            try:
                array = npz[name]
            except (ValueError, OSError, EOFError, zipfile.BadZipFile) as error:
                raise ValueError(
                    f"{path}: array {name} cannot be read ({type(error).__name__}: "
                    f"{str(error).splitlines()[0] if str(error) else ''}): expected a plain numeric array"
                ) from None
            _check(path, name, array, frames, sizes)
            if GT_SHAPES[name][:1] == ("T",) and frames is not None:
                array = array[:frames]
            out[name] = array
    return out


def read_gt_smoke(path: str | os.PathLike, frames: int, purpose: str) -> dict[str, np.ndarray]:
    """The true smoke at the input and at the novel view, ``smoke_input`` and ``smoke_novel`` (T,H,W) float32, checked."""
    return {k: v.astype(np.float32) for k, v in read_gt(path, ("smoke_input", "smoke_novel"), frames, purpose).items()}
