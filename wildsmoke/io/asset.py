"""asset.h5: the ready-to-use dynamic smoke asset (format in docs/asset.md), written and checked here.

Groups: ``/cameras`` (c2w, K; attrs width, height, fps), ``/visual`` (offsets and concatenated
per-frame Gaussians), ``/physical`` (offsets, positions, velocities), ``/grid`` (density,
velocity; attrs origin, voxel_size); root attrs train_frames, future_frames, buoyancy,
provenance. Every dataset carries ``units`` and ``shape`` attributes.
"""

import os
from typing import NamedTuple

import h5py
import numpy as np

from wildsmoke.io.atomic import atomic_path
from wildsmoke.io.h5 import open_h5, row_offsets, split_rows
from wildsmoke.io.provenance import dumps

VISUAL_FIELDS = {  # name: (per-particle trailing shape, units)
    "positions": ((3,), "world units"),
    "colors": ((), "grey radiance, [0, 1]"),
    "scales": ((3,), "Gaussian std-dev along its axes, world units"),
    "opacities": ((), "peak opacity, [0, 1]"),
    "rotations": ((4,), "unit quaternion (w, x, y, z), local-to-world"),
}
PHYSICAL_FIELDS = {
    "positions": ((3,), "world units"),
    "velocities": ((3,), "world units per second"),
}
UNIT_NORM_TOLERANCE = 1e-3  # |q| of a stored rotation must be 1 within this


class AssetCameras(NamedTuple):
    """``/cameras`` of an asset: c2w (T,4,4) OpenGL, K (T,3,3) px; width, height (px), fps; the root's train_frames."""

    c2w: np.ndarray
    K: np.ndarray
    width: int
    height: int
    fps: float
    train_frames: int


class Grid(NamedTuple):
    """Density (T,X,Y,Z) and velocity (T,X,Y,Z,3, world units / s) on cells of ``voxel_size`` from ``origin`` (3,)."""

    density: np.ndarray
    velocity: np.ndarray
    origin: np.ndarray
    voxel_size: float


def read_cameras(path: str | os.PathLike) -> AssetCameras:
    """The asset's cameras (a missing group or attribute raises ValueError naming the file)."""
    with open_h5(path) as f:
        try:
            cameras = f["cameras"]
            return AssetCameras(
                cameras["c2w"][()],
                cameras["K"][()],
                int(cameras.attrs["width"]),
                int(cameras.attrs["height"]),
                float(cameras.attrs["fps"]),
                int(f.attrs["train_frames"]),
            )
        except KeyError as error:
            raise ValueError(f"{path}: not an asset ({error}); see docs/asset.md") from None


def read_grid(path: str | os.PathLike, frames: slice | int = slice(None)) -> Grid:
    """The asset's ``/grid`` at ``frames`` (an int reads one frame: density (X,Y,Z), velocity (X,Y,Z,3))."""
    with open_h5(path) as f:
        if "grid" not in f:
            raise ValueError(f"{path}: not an asset (no /grid); see docs/asset.md")
        grid = f["grid"]
        return Grid(
            grid["density"][frames], grid["velocity"][frames], np.asarray(grid.attrs["origin"]), float(grid.attrs["voxel_size"])
        )


def read_simulation(path: str | os.PathLike) -> Grid:
    """A simulation's states, ``sim/{scenario}.h5`` (the simulate stage's output): density (S,X,Y,Z), velocity (S,X,Y,Z,3)."""
    with open_h5(path) as f:
        return Grid(f["density"][()], f["velocity"][()], np.asarray(f.attrs["origin"]), float(f.attrs["voxel_size"]))


def _concat(frames: list[dict[str, np.ndarray]], fields: dict) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    offsets = row_offsets([len(f["positions"]) for f in frames])
    return offsets, {name: np.concatenate([f[name] for f in frames]).astype(np.float32) for name in fields}


def write_asset(
    path: str | os.PathLike, cameras: dict, visual: list[dict], physical: list[dict], grid: dict, attrs: dict, provenance: dict
) -> None:
    """Write asset.h5 atomically.

    ``cameras``: c2w (T,4,4), K (T,3,3), width, height, fps. ``visual``/``physical``: one dict of
    per-particle arrays a frame (VISUAL_FIELDS / PHYSICAL_FIELDS). ``grid``: density (T,X,Y,Z),
    velocity (T,X,Y,Z,3), origin (3,), voxel_size. ``attrs``: train_frames, future_frames, buoyancy, ...
    """
    with atomic_path(path) as tmp:
        with h5py.File(tmp, "w") as f:
            group = f.create_group("cameras")
            _dataset(
                group, "c2w", cameras["c2w"], "camera-to-world, OpenGL (x right, y up, looks along -z), world units", "(T, 4, 4)"
            )
            _dataset(group, "K", cameras["K"], "intrinsics, pixels of width x height", "(T, 3, 3)")
            for key in ("width", "height", "fps"):
                group.attrs[key] = cameras[key]
            for name, frames, fields, count in (
                ("visual", visual, VISUAL_FIELDS, "N"),
                ("physical", physical, PHYSICAL_FIELDS, "M"),
            ):
                group = f.create_group(name)
                offsets, arrays = _concat(frames, fields)
                _dataset(group, "offsets", offsets, "frame t holds rows offsets[t]:offsets[t+1]", "(T+1,)")
                for field, (trailing, units) in fields.items():
                    shape = f"({count}{''.join(', ' + str(s) for s in trailing)})"
                    _dataset(group, field, arrays[field], units, shape)
            group = f.create_group("grid")
            _dataset(
                group, "density", grid["density"], "sum of o_i phi_i(x) over visual particles (opacity units)", "(T, X, Y, Z)"
            )
            _dataset(group, "velocity", grid["velocity"], "world units per second, components (x, y, z)", "(T, X, Y, Z, 3)")
            group.attrs["origin"] = np.asarray(grid["origin"], np.float32)
            group.attrs["voxel_size"] = float(grid["voxel_size"])
            group.attrs["layout"] = "cell (i,j,k) centre = origin + (i+0.5, j+0.5, k+0.5) * voxel_size; y up"
            for key, value in attrs.items():
                f.attrs[key] = value
            f.attrs["provenance"] = dumps(provenance)


def _dataset(group, name: str, data, units: str, shape: str) -> None:
    data = np.asarray(data)
    ds = group.create_dataset(name, data=data, compression="gzip" if data.size > 1 else None)
    ds.attrs["units"] = units
    ds.attrs["shape"] = shape


def read_frames_of(path: str | os.PathLike, group: str) -> list[dict[str, np.ndarray]]:
    """The per-frame particle arrays of ``/visual`` or ``/physical``."""
    fields = VISUAL_FIELDS if group == "visual" else PHYSICAL_FIELDS
    with open_h5(path) as f:
        offsets = f[group]["offsets"][()]
        arrays = {name: f[group][name][()] for name in fields}
    split = {name: split_rows(a, offsets) for name, a in arrays.items()}
    return [{name: rows[t] for name, rows in split.items()} for t in range(len(offsets) - 1)]


def validate_asset(path: str | os.PathLike) -> list[str]:
    """Every way ``path`` departs from docs/asset.md (empty when it is a valid asset)."""
    problems = []
    with open_h5(path) as f:
        for group in ("cameras", "visual", "physical", "grid"):
            if group not in f:
                problems.append(f"missing group /{group}")
        for key in ("train_frames", "future_frames", "buoyancy", "provenance"):
            if key not in f.attrs:
                problems.append(f"missing root attribute {key}")
        if problems:
            return problems
        frames = int(f.attrs["train_frames"]) + int(f.attrs["future_frames"])

        def check(ds_path: str, shape: tuple) -> np.ndarray | None:
            if ds_path not in f:
                problems.append(f"missing dataset /{ds_path}")
                return None
            ds = f[ds_path]
            for key in ("units", "shape"):
                if key not in ds.attrs:
                    problems.append(f"/{ds_path}: no '{key}' attribute")
            data = ds[()]
            if len(data.shape) != len(shape) or any(s is not None and s != d for s, d in zip(shape, data.shape)):
                problems.append(f"/{ds_path}: shape {data.shape}, expected {tuple('*' if s is None else s for s in shape)}")
            if np.issubdtype(data.dtype, np.floating) and not np.isfinite(data).all():
                problems.append(f"/{ds_path}: holds NaN or Inf")
            return data

        check("cameras/c2w", (frames, 4, 4))
        check("cameras/K", (frames, 3, 3))
        for key in ("width", "height", "fps"):
            if key not in f["cameras"].attrs:
                problems.append(f"/cameras: missing attribute {key}")
        for group, fields in (("visual", VISUAL_FIELDS), ("physical", PHYSICAL_FIELDS)):
            offsets = check(f"{group}/offsets", (frames + 1,))
            if offsets is None:
                continue
            if offsets[0] != 0 or np.any(np.diff(offsets) < 0):
                problems.append(f"/{group}/offsets: expected 0 first and non-decreasing")
            for field, (trailing, _) in fields.items():
                data = check(f"{group}/{field}", (int(offsets[-1]), *trailing))
                if group == "visual" and field == "rotations" and data is not None and len(data):
                    if np.abs(np.linalg.norm(data, axis=1) - 1).max() > UNIT_NORM_TOLERANCE:
                        problems.append("/visual/rotations: not unit quaternions")
                if group == "visual" and field in ("opacities", "colors") and data is not None and len(data):
                    if data.min() < 0 or data.max() > 1:
                        problems.append(f"/visual/{field}: outside [0, 1]")
        density = check("grid/density", (frames, None, None, None))
        if density is not None:
            check("grid/velocity", (frames, *density.shape[1:], 3))
            if density.size and density.min() < 0:
                problems.append("/grid/density: negative values")
        for key in ("origin", "voxel_size"):
            if key not in f["grid"].attrs:
                problems.append(f"/grid: missing attribute {key}")
        if "voxel_size" in f["grid"].attrs and not float(f["grid"].attrs["voxel_size"]) > 0:
            problems.append("/grid: voxel_size must be > 0")
    return problems


def summary(path: str | os.PathLike) -> list[str]:
    """A few lines describing an asset: frames, particles, grid, buoyancy, validity. An invalid asset gets only
    the line ``INVALID: `` and :func:`validate_asset`'s problems: the description reads what they may concern."""
    problems = validate_asset(path)
    if problems:
        return ["INVALID: " + "; ".join(problems)]
    with open_h5(path) as f:
        train, future = int(f.attrs["train_frames"]), int(f.attrs["future_frames"])
        vis = np.diff(f["visual"]["offsets"][()])
        phy = np.diff(f["physical"]["offsets"][()])
        shape = f["grid"]["density"].shape
        lines = [
            f"asset: {train} training + {future} future frames, {f['cameras'].attrs['width']}x{f['cameras'].attrs['height']} px "
            f"at {float(f['cameras'].attrs['fps']):g} fps",
            f"visual particles per frame: {vis.min()}-{vis.max()}; physical: {phy.min()}-{phy.max()}",
            f"grid: {shape[1:]} cells of {float(f['grid'].attrs['voxel_size']):.4g} world units, origin "
            f"{np.round(f['grid'].attrs['origin'], 4).tolist()}; buoyancy {float(f.attrs['buoyancy']):.4g}",
            "valid asset (docs/asset.md)",
        ]
    return lines
