"""Every stage output's HDF5 datasets, declared once: axes, units, value range, whether NaN is allowed.

``write_h5`` writes each dataset's ``units`` and ``shape`` attributes from here, and a later
stage's read is checked against it: a result that opens but holds the wrong thing (another
version's layout, a hand-edited file, a stage that wrote NaN) is refused with one line naming the
file, the dataset and what was expected, before the reading stage's costly work. Keyed by the
file's kind (its name, ``frames.h5``; ``simulation.h5`` for ``sim/{scenario}.h5``) and the
dataset; the asset's layout is ``wildsmoke/io/asset.py``'s (``docs/asset.md``).
"""

import dataclasses
import os
from pathlib import Path

import numpy as np

RANGE_SLACK = 1e-4  # float32 rounding past a bound (smoothed masks, composited opacities) is not an error


@dataclasses.dataclass(frozen=True)
class DatasetFormat:
    """A dataset's axes (names, or fixed sizes as digits), units and shape in words, value bounds (None: unbounded), NaN."""

    axes: str
    units: str
    shape: str
    low: float | None = None
    high: float | None = None
    nan_allowed: bool = False

    def attributes(self) -> dict[str, str]:
        """The attributes ``write_h5`` puts on the dataset."""
        return {"units": self.units, "shape": self.shape}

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


RADIANCE = "premultiplied grey radiance on black, [0, 1]"
STEPS = "(steps,)"

FORMATS: dict[tuple[str, str], DatasetFormat] = {
    ("frames.h5", "frames"): DatasetFormat("T,H,W,3", "RGB in [0, 1]", "(T, H, W, 3)", 0.0, 1.0),
    ("masks.h5", "masks"): DatasetFormat("T,H,W", "smoke mask f_g(M) in [0, 1] (> 0.5 = smoke)", "(T, H, W)", 0.0, 1.0),
    ("background.h5", "background"): DatasetFormat("T,H,W,3", "clean background RGB in [0, 1]", "(T, H, W, 3)"),
    ("smoke.h5", "smoke"): DatasetFormat("T,H,W", RADIANCE, "(T, H, W)", 0.0),
    ("smoke.h5", "alpha"): DatasetFormat("T,H,W", "opacity, [0, 1]", "(T, H, W)", 0.0, 1.0),
    ("cameras.h5", "c2w"): DatasetFormat(
        "T,4,4", "camera-to-world, OpenGL (x right, y up, looks along -z), world units", "(T, 4, 4)"
    ),
    ("cameras.h5", "K"): DatasetFormat("T,3,3", "intrinsics in px of the working size", "(T, 3, 3)"),
    ("cameras.h5", "source_to_world"): DatasetFormat("4,4", "similarity from the backend's own world", "(4, 4)"),
    ("cameras.h5", "depth"): DatasetFormat(
        "T,H,W",
        "depth of each pixel's surface along the camera's view axis, world units; NaN = not measured "
        "(attribute depth_from: DUSt3R pointmaps or the built-in plane sweep)",
        "(T, H, W)",
        0.0,
        nan_allowed=True,
    ),
    ("geometry.h5", "c2w"): DatasetFormat(
        "T,4,4", "camera-to-world, OpenGL, DUSt3R's world flipped by F (cameras.h5's source_to_world maps it)", "(T, 4, 4)"
    ),
    ("geometry.h5", "K"): DatasetFormat("T,3,3", "intrinsics in px of the working size", "(T, 3, 3)"),
    ("geometry.h5", "depth"): DatasetFormat(
        "T,H,W",
        "depth of each pixel's surface along the camera's view axis, DUSt3R's world units; NaN = not confident",
        "(T, H, W)",
        0.0,
        nan_allowed=True,
    ),
    ("geometry.h5", "pts3d"): DatasetFormat(
        "T,h,w,3", "DUSt3R's pointmap in its own (OpenCV) world; NaN = a dropped pixel", "(T, h, w, 3)", nan_allowed=True
    ),
    ("geometry.h5", "conf"): DatasetFormat("T,h,w", "DUSt3R's raw confidence (>= 1)", "(T, h, w)", 1.0),
    ("points.h5", "points"): DatasetFormat("N,3", "world units, smoke centroid at the origin", "(N, 3)"),
    ("points.h5", "frame_points"): DatasetFormat(
        "P,3", "world units; frame t's smoke surface points are rows frame_offsets[t]:frame_offsets[t+1]", "(P, 3)"
    ),
    ("points.h5", "frame_offsets"): DatasetFormat("T1", "row index into frame_points", "(T+1,)", 0.0),
    ("views.h5", "images"): DatasetFormat("T,V,H,W", RADIANCE, "(T, V, H, W)", 0.0),
    ("views.h5", "alpha"): DatasetFormat("T,V,H,W", "opacity, [0, 1]", "(T, V, H, W)", 0.0, 1.0),
    ("views.h5", "c2w"): DatasetFormat("T,V,4,4", "camera-to-world, OpenGL, world units", "(T, V, 4, 4)"),
    ("views.h5", "azimuth_deg"): DatasetFormat("V", "deg, relative to each frame's own camera", "(V,)"),
    ("views.h5", "weights"): DatasetFormat("T,V", "loss weight w_t = w_min + (1 - w_min) exp(-k (t - t0))", "(T, V)", 0.0),
    ("prior_data.h5", "input_smoke"): DatasetFormat("N,3,S,S", RADIANCE, "(N, 3, S, S): frames t-1, t, t+1", 0.0),
    ("prior_data.h5", "input_alpha"): DatasetFormat("N,3,S,S", "opacity, [0, 1]", "(N, 3, S, S)", 0.0, 1.0),
    ("prior_data.h5", "view_smoke"): DatasetFormat("N,V,S,S", RADIANCE, "(N, V, S, S): frame t at each offset", 0.0),
    ("prior_data.h5", "view_alpha"): DatasetFormat("N,V,S,S", "opacity, [0, 1]", "(N, V, S, S)", 0.0, 1.0),
    ("prior_data.h5", "offsets"): DatasetFormat("V", "deg, azimuth about the pivot from the input camera", "(V,)"),
    ("prior_data.h5", "pivot"): DatasetFormat("N,3", "world units: the views' orbit centre, a centroid of frame <= t", "(N, 3)"),
    ("prior_data.h5", "points"): DatasetFormat(
        "N,P,3", "world units: smoke points of the pivot's frame, by density", "(N, P, 3)"
    ),
    ("prior_data.h5", "frame_points"): DatasetFormat("N,P,3", "world units: smoke points of frame t, by density", "(N, P, 3)"),
    ("prior_data.h5", "c2w"): DatasetFormat("N,4,4", "input camera-to-world, OpenGL, world units", "(N, 4, 4)"),
    ("prior_data.h5", "k"): DatasetFormat("N,3,3", "intrinsics, px", "(N, 3, 3)"),
    ("prior_data.h5", "pitch_deg"): DatasetFormat("N", "deg, the input camera's pitch", "(N,)"),
    ("prior_data.h5", "focal_factor"): DatasetFormat("N", "focal length / image width", "(N,)", 0.0),
    ("prior_data.h5", "sigma_scale"): DatasetFormat("N", "extinction per unit density, 1 / world unit", "(N,)", 0.0),
    ("prior_data.h5", "plume"): DatasetFormat("N", "index of the simulated plume", "(N,)", 0.0),
    ("prior_data.h5", "frame"): DatasetFormat("N", "frame t of that plume", "(N,)", 0.0),
    ("physical.h5", "positions"): DatasetFormat("T,M,3", "world units", "(T, M, 3)"),
    ("physical.h5", "velocities"): DatasetFormat("T,M,3", "world units per second (displacement per frame x fps)", "(T, M, 3)"),
    ("physical.h5", "future_start_velocity"): DatasetFormat(
        "M,3", "world units per second the first future PBF step starts from (the smoke's flow across the sight)", "(M, 3)"
    ),
    ("physical.h5", "losses"): DatasetFormat("S", "training loss per step", STEPS),
    ("physical.h5", "frame_of_step"): DatasetFormat("S", "frame fitted at each step", STEPS),
    ("physical.h5", "buoyancy_per_frame"): DatasetFormat("T", "PBF buoyancy after each training frame", "(T_train,)"),
    ("visual.h5", "positions"): DatasetFormat("T,N,3", "world units", "(T, N, 3)"),
    ("visual.h5", "scales"): DatasetFormat("T,N,3", "std-dev, world units", "(T, N, 3)"),
    ("visual.h5", "rotations"): DatasetFormat("T,N,4", "unit quaternion (w, x, y, z)", "(T, N, 4)"),
    ("visual.h5", "opacities"): DatasetFormat("T,N", "[0, 1]", "(T, N)"),
    ("visual.h5", "colors"): DatasetFormat("T,N", "grey radiance [0, 1]", "(T, N)"),
    ("visual.h5", "losses"): DatasetFormat("S", "training loss per step", STEPS),
    ("visual.h5", "frame_of_step"): DatasetFormat("S", "frame fitted at each step", STEPS),
    ("predictions.h5", "input_view"): DatasetFormat("T,H,W", RADIANCE + ", along the estimated input cameras", "(T, H, W)"),
    ("predictions.h5", "input_alpha"): DatasetFormat("T,H,W", "opacity [0, 1], along the estimated input cameras", "(T, H, W)"),
    ("predictions.h5", "novel_view"): DatasetFormat("T,H,W", RADIANCE + ", from the estimated camera of frame 0", "(T, H, W)"),
    ("predictions.h5", "novel_alpha"): DatasetFormat(
        "T,H,W", "opacity [0, 1], from the estimated camera of frame 0", "(T, H, W)"
    ),
    ("simulation.h5", "density"): DatasetFormat(
        "S,X,Y,Z", "as the asset's /grid/density", "(S, X, Y, Z), S = steps + 1, 0 = the start"
    ),
    ("simulation.h5", "velocity"): DatasetFormat("S,X,Y,Z,3", "world units per second, cell-centred", "(S, X, Y, Z, 3)"),
    ("simulation.h5", "cg_iterations"): DatasetFormat("S", "pressure CG iterations of each step (all substeps)", STEPS),
    ("simulation.h5", "substeps"): DatasetFormat("S", "substeps of each step (CFL)", STEPS),
    ("simulation.h5", "cfl"): DatasetFormat("S", "max |u| dt in cells at the start of each step", STEPS),
}
KINDS = {kind for kind, _ in FORMATS}


def dataset_format(path: str | os.PathLike, name: str, kind: str | None = None) -> DatasetFormat | None:
    """The declared format of dataset ``name`` in a file of ``kind`` (default: the file's name), or None."""
    return FORMATS.get((kind or Path(path).name, name))


def check_dataset(path: str | os.PathLike, name: str, data: np.ndarray) -> np.ndarray:
    """``data``, read from dataset ``name`` of ``path``, if it fits its format (:data:`FORMATS`); else ValueError naming both."""
    expected = dataset_format(path, name)
    problem = expected.problem(np.asarray(data)) if expected else None
    if problem:
        raise ValueError(
            f"{path}: dataset {name} {problem}; rebuild it: delete it, or rerun the rule that makes it with --forcerun RULE"
        )
    return data
