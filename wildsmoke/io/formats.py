"""What each stage's HDF5 datasets hold: axes, value range and whether NaN is allowed, checked when a later stage reads them.

A result that opens but holds the wrong thing (another version's layout, a hand-edited file, a
stage that wrote NaN) is refused with one line naming the file, the dataset and what was
expected, before the reading stage's costly work. Keyed by the file's name (``frames.h5``) and
the dataset; files and datasets not listed are read unchecked.
"""

import dataclasses
import os
from pathlib import Path

import numpy as np

RANGE_SLACK = 1e-4  # float32 rounding past a bound (smoothed masks, composited opacities) is not an error


@dataclasses.dataclass(frozen=True)
class DatasetFormat:
    """A dataset's axes (names, or fixed sizes as digits), value bounds (None: unbounded) and whether NaN may appear."""

    axes: str
    low: float | None = None
    high: float | None = None
    nan_allowed: bool = False

    def problem(self, data: np.ndarray) -> str | None:
        """What about ``data`` breaks this format, or None."""
        axes = self.axes.split(",")
        if data.ndim != len(axes) or any(a.isdigit() and int(a) != n for a, n in zip(axes, data.shape)):
            return f"has shape {data.shape}, expected ({self.axes})"
        if not (np.issubdtype(data.dtype, np.number) or data.dtype == bool):
            return f"has dtype {data.dtype}, expected numbers"
        if data.size == 0 or data.dtype.kind not in "fc":
            return None
        nan = np.isnan(data)
        if np.isinf(data).any() or (nan.any() and not self.nan_allowed):
            return f"holds {int((~np.isfinite(data)).sum())} NaN or infinite values, expected finite numbers"
        values = data[~nan] if nan.any() else data
        if values.size and self.low is not None and values.min() < self.low - RANGE_SLACK:
            return f"has values down to {values.min():.4g}, expected at least {self.low:g}"
        if values.size and self.high is not None and values.max() > self.high + RANGE_SLACK:
            return f"has values up to {values.max():.4g}, expected at most {self.high:g}"
        return None


FORMATS: dict[tuple[str, str], DatasetFormat] = {
    ("frames.h5", "frames"): DatasetFormat("T,H,W,3", 0.0, 1.0),
    ("masks.h5", "masks"): DatasetFormat("T,H,W", 0.0, 1.0),
    ("background.h5", "background"): DatasetFormat("T,H,W,3"),
    ("smoke.h5", "smoke"): DatasetFormat("T,H,W", 0.0),
    ("smoke.h5", "alpha"): DatasetFormat("T,H,W", 0.0, 1.0),
    ("cameras.h5", "c2w"): DatasetFormat("T,4,4"),
    ("cameras.h5", "K"): DatasetFormat("T,3,3"),
    ("cameras.h5", "depth"): DatasetFormat("T,H,W", 0.0, nan_allowed=True),
    ("points.h5", "points"): DatasetFormat("N,3"),
    ("points.h5", "frame_points"): DatasetFormat("P,3"),
    ("points.h5", "frame_offsets"): DatasetFormat("T1", 0.0),
    ("views.h5", "images"): DatasetFormat("T,V,H,W", 0.0),
    ("views.h5", "alpha"): DatasetFormat("T,V,H,W", 0.0, 1.0),
    ("views.h5", "c2w"): DatasetFormat("T,V,4,4"),
    ("views.h5", "azimuth_deg"): DatasetFormat("V"),
    ("views.h5", "weights"): DatasetFormat("T,V", 0.0),
    ("physical.h5", "positions"): DatasetFormat("T,M,3"),
    ("physical.h5", "velocities"): DatasetFormat("T,M,3"),
    ("visual.h5", "positions"): DatasetFormat("T,N,3"),
}


def check_dataset(path: str | os.PathLike, name: str, data: np.ndarray) -> np.ndarray:
    """``data``, read from dataset ``name`` of ``path``, if it fits its format (:data:`FORMATS`); else ValueError naming both."""
    expected = FORMATS.get((Path(path).name, name))
    problem = expected.problem(np.asarray(data)) if expected else None
    if problem:
        raise ValueError(f"{path}: dataset {name} {problem}; rebuild it: delete it, or rerun the rule that makes it "
                         "with --forcerun RULE")
    return data
