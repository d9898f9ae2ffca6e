"""Gaussian splat .ply files in the layout of 3D Gaussian Splatting (Kerbl et al. 2023, the INRIA code).

Binary little-endian, one float32 vertex a Gaussian with properties PROPERTIES, stored as the
pre-activation parameters the splat viewers expect: colour as the band-0 spherical-harmonic
coefficient, opacity as a logit, scales as logs, rotation as a unit quaternion (w, x, y, z).
"""

import os
from pathlib import Path

import numpy as np

from wildsmoke.io.atomic import atomic_path

SH_C0 = 0.28209479177387814  # band-0 real spherical harmonic, 1 / (2 sqrt(pi)): colour = 0.5 + SH_C0 * f_dc
PROPERTIES = (
    "x",
    "y",
    "z",
    "nx",
    "ny",
    "nz",
    "f_dc_0",
    "f_dc_1",
    "f_dc_2",
    "opacity",
    "scale_0",
    "scale_1",
    "scale_2",
    "rot_0",
    "rot_1",
    "rot_2",
    "rot_3",
)
OPACITY_EPS = 1e-6  # opacities clipped to [eps, 1 - eps] so the stored logit is finite (|logit| <= 13.8)
MIN_SCALE = 1e-12  # std-devs floored here so the stored log is finite (log >= -27.6)
MIN_QUAT_NORM = 1e-12  # a shorter quaternion carries no rotation: stored as the identity
HEADER_END = b"end_header\n"


def write_splat_ply(
    path: str | os.PathLike,
    positions: np.ndarray,
    colors: np.ndarray,
    scales: np.ndarray,
    opacities: np.ndarray,
    rotations: np.ndarray,
) -> None:
    """Write N Gaussians atomically: positions (N,3), colors (N,) grey in [0,1], scales (N,3) std-devs
    (world units), opacities (N,) in [0,1], rotations (N,4) quaternions (w, x, y, z), normalised here."""
    n = len(np.asarray(positions))
    arrays = {}
    for name, value, trailing in (
        ("positions", positions, (3,)),
        ("colors", colors, ()),
        ("scales", scales, (3,)),
        ("opacities", opacities, ()),
        ("rotations", rotations, (4,)),
    ):
        value = np.asarray(value, np.float64)
        if value.shape != (n, *trailing):
            raise ValueError(f"{name}: expected shape {(n, *trailing)}, got {value.shape}")
        if not np.isfinite(value).all():
            raise ValueError(f"{name}: holds NaN or Inf")
        arrays[name] = value
    opacity = np.clip(arrays["opacities"], OPACITY_EPS, 1 - OPACITY_EPS)
    norm = np.linalg.norm(arrays["rotations"], axis=1, keepdims=True)
    rotations = np.where(norm > MIN_QUAT_NORM, arrays["rotations"] / np.maximum(norm, MIN_QUAT_NORM), [1, 0, 0, 0])
    columns = [
        arrays["positions"],
        np.zeros((n, 3)),
        np.repeat((arrays["colors"][:, None] - 0.5) / SH_C0, 3, axis=1),
        np.log(opacity / (1 - opacity))[:, None],
        np.log(np.maximum(arrays["scales"], MIN_SCALE)),
        rotations,
    ]
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {n}"]
    header += [f"property float {name}" for name in PROPERTIES]
    data = np.concatenate(columns, axis=1).astype("<f4")
    with atomic_path(path) as tmp:
        tmp.write_bytes(("\n".join(header) + "\n").encode("ascii") + HEADER_END + data.tobytes())


def write_splat_sequence(folder: str | os.PathLike, frames: list[dict[str, np.ndarray]]) -> dict:
    """``folder/frame.0001.ply``, ... one a frame (dicts of positions, colors, scales, opacities, rotations, as
    :func:`write_splat_ply` takes them) -> the export report's entry: files, first, splats a frame."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    for t, frame in enumerate(frames):
        write_splat_ply(
            folder / f"frame.{t + 1:04d}.ply",
            frame["positions"],
            frame["colors"],
            frame["scales"],
            frame["opacities"],
            frame["rotations"],
        )
    return {"files": len(frames), "first": str(folder / "frame.0001.ply"), "splats": [len(f["positions"]) for f in frames]}


def read_splat_ply(path: str | os.PathLike) -> dict:
    """A splat .ply's Gaussians, activations undone: positions (N,3), colors (N,) (grey: the mean of the
    three f_dc channels), scales (N,3), opacities (N,), rotations (N,4) as stored; plus ``properties``,
    the header's property names in order."""
    data = Path(path).read_bytes()
    end = data.find(HEADER_END)
    if not data.startswith(b"ply\n"):
        raise ValueError(f"{path}: not a PLY file (no 'ply' first line)")
    if end < 0:
        raise ValueError(f"{path}: PLY header without 'end_header' (truncated?)")
    try:
        lines = data[:end].decode("ascii").splitlines()[1:]
    except UnicodeDecodeError as error:
        raise ValueError(f"{path}: header byte {error.start} is not ASCII (corrupt PLY header)") from error
    if "format binary_little_endian 1.0" not in lines:
        raise ValueError(f"{path}: only binary little-endian PLY is read")
    vertex = [line.split() for line in lines if line.startswith("element vertex ")]
    properties = [line.split() for line in lines if line.startswith("property ")]
    if len(vertex) != 1 or sum(line.startswith("element ") for line in lines) != 1:
        raise ValueError(f"{path}: expected exactly one element, 'vertex'")
    if len(vertex[0]) != 3 or not vertex[0][2].isdigit():
        raise ValueError(f"{path}: header line {' '.join(vertex[0])!r} lacks a vertex count")
    if any(len(p) != 3 or p[1] != "float" for p in properties):
        raise ValueError(f"{path}: only float vertex properties ('property float NAME') are read")
    names = [p[2] for p in properties]
    if missing := [name for name in PROPERTIES if name not in names]:
        raise ValueError(f"{path}: no {', '.join(missing)} properties")
    n = int(vertex[0][2])
    body = data[end + len(HEADER_END) :]
    if len(body) != n * len(names) * 4:
        raise ValueError(f"{path}: {len(body)} bytes of data for {n} vertices of {len(names)} floats")
    table = np.frombuffer(body, "<f4").reshape(n, len(names)).astype(np.float64)
    column = {name: table[:, i] for i, name in enumerate(names)}

    def stack(*keys):
        return np.stack([column[k] for k in keys], axis=1)

    return {
        "positions": stack("x", "y", "z"),
        "colors": 0.5 + SH_C0 * stack("f_dc_0", "f_dc_1", "f_dc_2").mean(axis=1),
        "scales": np.exp(stack("scale_0", "scale_1", "scale_2")),
        "opacities": 1 / (1 + np.exp(-column["opacity"])),
        "rotations": stack("rot_0", "rot_1", "rot_2", "rot_3"),
        "properties": names,
    }
