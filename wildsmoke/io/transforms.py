"""Reading calibrated cameras from a NeRF-style ``info.json`` (the scene's ``transforms:``).

The layout is HyFluid's / ScalarFlow's: ``train_videos`` and ``test_videos`` are lists of
entries, one a video, each with ``file_name``, ``transform_matrix`` (camera-to-world, OpenGL,
4x4; or one 4x4 a frame), ``camera_angle_x`` (rad, horizontal field of view), optionally
``camera_hw`` ([H, W] px the calibration refers to) and ``frame_num``. The scene's video is
the entry whose ``file_name`` is the video's file name.
"""

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wildsmoke.io.listing import few

ENTRY_LISTS = ("train_videos", "test_videos")
REQUIRED_KEYS = ("transform_matrix", "camera_angle_x")
# A camera-to-world matrix is a rigid transform: its rotation part R has det(R) = 1 and
# R^T R = I. The calibrated files hold float32 values written as JSON (ScalarFlow's are
# within 1e-7 of both); 1e-3 passes any such rounding and refuses a scaled, sheared or
# mirrored matrix.
RIGID_TOLERANCE = 1e-3
ASPECT_TOLERANCE = 0.01  # relative: camera_hw's W/H against the video's


@dataclass(frozen=True)
class CalibratedView:
    """One video's calibrated camera, checked."""

    file_name: str
    transform_matrix: np.ndarray  # (4, 4) static, or (T, 4, 4) one a frame, float64, OpenGL c2w
    camera_angle_x: float  # rad, in (0, pi)
    camera_hw: tuple[int, int] | None  # (H, W) px the calibration refers to, if the entry says


def _matrix(value, where: str, frames: int) -> np.ndarray:
    """``transform_matrix`` -> (4,4) or (frames,4,4) float64 rigid camera-to-world."""
    try:
        matrix = np.asarray(value, np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: transform_matrix is not a 4x4 list of numbers") from None
    if matrix.ndim == 3 and matrix.shape[1:] == (4, 4):
        if len(matrix) < frames:
            raise ValueError(
                f"{where}: transform_matrix has {len(matrix)} per-frame matrices, "
                f"expected at least frames.total = {frames} (or one 4x4 for a static camera)"
            )
        matrix = matrix[:frames]
    elif matrix.shape != (4, 4):
        raise ValueError(f"{where}: transform_matrix has shape {matrix.shape}, expected (4, 4) (or (T, 4, 4), one a frame)")
    stack = matrix.reshape(-1, 4, 4)
    bad = ~np.isfinite(stack).all(axis=(1, 2))
    if bad.any():
        raise ValueError(f"{where}: transform_matrix{_index(matrix, bad)} holds NaN or inf: expected finite numbers")
    bottom = np.abs(stack[:, 3] - np.array([0.0, 0.0, 0.0, 1.0])).max(axis=1) > RIGID_TOLERANCE
    if bottom.any():
        row = stack[np.flatnonzero(bottom)[0], 3].tolist()
        raise ValueError(f"{where}: transform_matrix{_index(matrix, bottom)} last row {row}, expected [0, 0, 0, 1]")
    rotation = stack[:, :3, :3]
    det = np.linalg.det(rotation)
    off = np.abs(np.einsum("nji,njk->nik", rotation, rotation) - np.eye(3)).max(axis=(1, 2))
    bad = (np.abs(det - 1.0) > RIGID_TOLERANCE) | (off > RIGID_TOLERANCE)
    if bad.any():
        i = np.flatnonzero(bad)[0]
        raise ValueError(
            f"{where}: transform_matrix{_index(matrix, bad)} is not a rigid transform: rotation part has "
            f"det {det[i]:.6g} and max |R^T R - I| {off[i]:.3g}, expected det 1 and R^T R = I within "
            f"{RIGID_TOLERANCE:g} (RIGID_TOLERANCE; a camera-to-world matrix without scale)"
        )
    return matrix


def _index(matrix: np.ndarray, bad: np.ndarray) -> str:
    """`` [t]`` naming the first bad frame of per-frame matrices, else ''."""
    return f" [{int(np.flatnonzero(bad)[0])}]" if matrix.ndim == 3 else ""


def parse_transforms(
    text: str, name: str, video_name: str, frames: int, source_hw: tuple[int, int] | None = None
) -> CalibratedView:
    """The checked entry of ``video_name`` in the JSON ``text`` (read from file ``name``).

    frames: frames.total (per-frame matrices and ``frame_num`` must cover it); source_hw:
    the video's (H, W) px, checked against the entry's ``camera_hw`` aspect ratio. Raises
    ValueError naming the file, the entry and the key, what is wrong and what was expected.
    """
    if not text.strip():
        raise ValueError(f"{name}: empty file: expected a JSON object with {' / '.join(ENTRY_LISTS)}")
    try:
        info = json.loads(text)
    except json.JSONDecodeError as error:
        raise ValueError(f"{name}: invalid JSON at line {error.lineno}, column {error.colno}: {error.msg}") from None
    if not isinstance(info, dict):
        raise ValueError(f"{name}: top level is a JSON {type(info).__name__}, expected an object with {' / '.join(ENTRY_LISTS)}")
    if not any(k in info for k in ENTRY_LISTS):
        raise ValueError(
            f"{name}: no key {' or '.join(repr(k) for k in ENTRY_LISTS)}: expected lists of video "
            f"entries (file_name, transform_matrix, camera_angle_x); has keys {sorted(info)[:10]}"
        )
    entries = []  # (label, entry)
    for key in ENTRY_LISTS:
        listed = info.get(key, [])
        if not isinstance(listed, list):
            raise ValueError(f"{name}: {key} is a JSON {type(listed).__name__}, expected a list of video entries")
        for i, entry in enumerate(listed):
            label = f"{key}[{i}]"
            if not isinstance(entry, dict):
                raise ValueError(f"{name}: {label} is a JSON {type(entry).__name__}, expected an object")
            if not isinstance(entry.get("file_name"), str):
                raise ValueError(f"{name}: {label}: missing key 'file_name' (a string): expected the video's file name")
            entries.append((label, entry))
    chosen = [(label, e) for label, e in entries if e["file_name"] == video_name]
    if not chosen:
        names = [e["file_name"] for _, e in entries]
        shown = few([repr(n) for n in names])
        raise ValueError(
            f"{name}: no entry with file_name {video_name!r} (the scene's video); found {len(names)}: {shown or 'none'}"
        )
    if len(chosen) > 1:
        raise ValueError(
            f"{name}: {len(chosen)} entries with file_name {video_name!r} "
            f"({', '.join(label for label, _ in chosen)}): expected one"
        )
    label, entry = chosen[0]
    where = f"{name}: {label} ({video_name!r})"
    for key in REQUIRED_KEYS:
        if key not in entry:
            raise ValueError(f"{where}: missing key {key!r}: expected {', '.join(REQUIRED_KEYS)}")
    angle = entry["camera_angle_x"]
    if isinstance(angle, bool) or not isinstance(angle, (int, float)) or not 0.0 < angle < math.pi:
        raise ValueError(f"{where}: camera_angle_x = {angle!r}: expected a number in (0, pi) rad (the horizontal field of view)")
    hw = entry.get("camera_hw")
    if hw is not None:
        if (
            not isinstance(hw, list)
            or len(hw) != 2
            or not all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in hw)
        ):
            raise ValueError(f"{where}: camera_hw = {hw!r}: expected [H, W], two positive integers (px)")
        if source_hw is not None:
            aspect, video_aspect = hw[1] / hw[0], source_hw[1] / source_hw[0]
            if abs(aspect / video_aspect - 1.0) > ASPECT_TOLERANCE:
                raise ValueError(
                    f"{where}: camera_hw = {hw} (HxW, aspect {aspect:.4g}) does not match the video's "
                    f"{source_hw[0]}x{source_hw[1]} (HxW, aspect {video_aspect:.4g}): expected the same "
                    f"aspect within {ASPECT_TOLERANCE:.0%} (ASPECT_TOLERANCE)"
                )
        hw = (hw[0], hw[1])
    count = entry.get("frame_num")
    if count is not None:
        if isinstance(count, bool) or not isinstance(count, int):
            raise ValueError(f"{where}: frame_num = {count!r}: expected an integer")
        if count < frames:
            raise ValueError(f"{where}: frame_num = {count}: expected at least frames.total = {frames}")
    matrix = _matrix(entry["transform_matrix"], where, frames)
    return CalibratedView(video_name, matrix, float(angle), hw)


def read_transforms(
    path: str | os.PathLike, video_name: str, frames: int, source_hw: tuple[int, int] | None = None
) -> CalibratedView:
    """:func:`parse_transforms` of the file at ``path``; errors name the file."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: {'a folder' if path.exists() else 'no such file'}: expected a transforms JSON file")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as error:
        raise ValueError(f"{path}: not UTF-8 text (byte {error.start}): expected a transforms JSON file") from None
    return parse_transforms(text, str(path), video_name, frames, source_hw)
