"""Reading the input clip: a video file (mp4/avi/mov) or a folder of png/jpg frames."""

import contextlib
import itertools
import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from wildsmoke.core.imaging import resize_stack, working_size
from wildsmoke.io.listing import few
from wildsmoke.settings import check_settings, setting

VIDEO_SUFFIXES = (".mp4", ".avi", ".mov")
FRAME_SUFFIXES = (".png", ".jpg", ".jpeg")
# The first bytes of each frame type: a file whose suffix says image but whose bytes do not is
# refused before any frame is decoded.
FRAME_SIGNATURES = {".png": b"\x89PNG\r\n\x1a\n", ".jpg": b"\xff\xd8\xff", ".jpeg": b"\xff\xd8\xff"}
# Smallest side (px) of a frame: the stages are tested down to the 32 px test clips, and
# DehazeFormer's reflect padding to multiples of 32 (dehaze.PAD_MULTIPLE) fails at 16 px.
MIN_FRAME_SIDE_PX = 32
OPAQUE_8BIT, OPAQUE_16BIT = 255, 65535  # alpha of a fully opaque pixel
UINT16_TO_UINT8 = 257.0  # 65535 / 255: 16-bit frames are scaled, not truncated, to 8 bits


def frame_files(folder: str | os.PathLike) -> list[Path]:
    """The frame images of a folder, in name order."""
    folder = Path(folder)
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in FRAME_SUFFIXES)


def _check_count(source: Path, count: int) -> None:
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
        raise ValueError(f"{source}: asked for {count!r} frames: expected frames.total >= 1")


def _check_size(where: Path, height: int, width: int) -> None:
    if min(height, width) < MIN_FRAME_SIDE_PX:
        raise ValueError(
            f"{where}: frames are {width}x{height} px (WxH): expected at least "
            f"{MIN_FRAME_SIDE_PX} px on each side (MIN_FRAME_SIDE_PX)"
        )


def _check_frame_file(file: Path) -> None:
    """Refuse an empty frame file or one whose first bytes are not its suffix's type (no decoding)."""
    with open(file, "rb") as handle:
        head = handle.read(8)
    if not head:
        raise ValueError(f"{file}: empty file (0 bytes): expected a {file.suffix.lower()[1:].upper()} frame")
    signature = FRAME_SIGNATURES[file.suffix.lower()]
    if not head.startswith(signature):
        kind = "PNG" if file.suffix.lower() == ".png" else "JPEG"
        raise ValueError(f"{file}: not a {kind} file (starts with {head[:8]!r}, expected {signature!r})")


def _decode_frame(file: Path) -> np.ndarray:
    """One frame file -> (H,W,3) uint8 RGB.

    Grey frames are repeated into RGB; 16-bit frames are scaled to 8 bits (/ 257); an alpha
    channel is dropped where every pixel is opaque and refused otherwise (the colour under a
    transparent pixel is undefined, so the frame would hold made-up pixels).
    """
    if file.suffix.lower() != ".png":  # JPEG: no alpha, 8 bit; IMREAD_COLOR applies EXIF orientation
        image = cv2.imread(str(file), cv2.IMREAD_COLOR)
        if image is None:
            raise ValueError(f"{file}: cannot decode as a JPEG image (truncated or corrupt)")
        return image[..., ::-1]
    image = cv2.imread(str(file), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise ValueError(f"{file}: cannot decode as a PNG image (truncated or corrupt)")
    if image.dtype not in (np.uint8, np.uint16):
        raise ValueError(f"{file}: {image.dtype} pixels: expected an 8- or 16-bit PNG")
    if image.ndim == 2:
        image = np.repeat(image[..., None], 3, axis=2)
    if image.shape[2] == 4:
        opaque = OPAQUE_8BIT if image.dtype == np.uint8 else OPAQUE_16BIT
        clear = float(np.mean(image[..., 3] < opaque))
        if clear > 0.0:
            raise ValueError(
                f"{file}: alpha channel with {100.0 * clear:.3g}% of the pixels not opaque: expected "
                "opaque frames (flatten the frames onto their background first)"
            )
        image = image[..., :3]
    if image.dtype == np.uint16:
        image = np.round(image / UINT16_TO_UINT8).astype(np.uint8)
    return image[..., ::-1]


def _folder_frames(source: Path, count: int) -> Iterator[np.ndarray]:
    """The first ``count`` frames of a folder, decoded one at a time (every file's type checked first)."""
    files = frame_files(source)
    if len(files) < count:
        others = sorted(p.name for p in source.iterdir() if p.suffix.lower() not in FRAME_SUFFIXES)
        found = f"; other files: {few(others)}" if others else ""
        raise ValueError(
            f"{source}: holds {len(files)} frames ({'/'.join(FRAME_SUFFIXES)}){found}; expected at least frames.total = {count}"
        )
    files = files[:count]
    for file in files:  # every file's type before decoding any
        _check_frame_file(file)
    first = None
    for file in files:
        image = _decode_frame(file)
        if first is None:
            _check_size(file, *image.shape[:2])
            first = image.shape
        elif image.shape != first:
            raise ValueError(
                f"{file}: size {image.shape[1]}x{image.shape[0]} px (WxH) differs from the first frame's "
                f"{first[1]}x{first[0]} ({files[0].name}): expected one size for all frames"
            )
        yield image


def _video_frames(source: Path, count: int, capture: cv2.VideoCapture) -> Iterator[np.ndarray]:
    """The first ``count`` frames of an opened video, decoded one at a time."""
    decoded = 0
    while decoded < count:
        ok, image = capture.read()
        if not ok:
            break
        if decoded == 0:
            _check_size(source, *image.shape[:2])
        decoded += 1
        yield image[..., ::-1]
    if decoded == 0:
        raise ValueError(f"{source}: no frame could be decoded (corrupt or unsupported codec)")
    if decoded < count:
        raise ValueError(f"{source}: decoded {decoded} frames, expected at least frames.total = {count}")


@contextlib.contextmanager
def _decoded(source: str | os.PathLike, count: int):
    """``(frames, fps or None)``: an iterator over the first ``count`` frames of ``source`` ((H,W,3) uint8 RGB,
    each checked as it comes) and the clip's frame rate; the checks of :func:`read_frames`."""
    source = Path(source)
    _check_count(source, count)
    if not source.exists():
        raise ValueError(f"{source}: no such video file or frame folder")
    if source.is_dir():
        yield _folder_frames(source, count), None
        return
    if source.suffix.lower() not in VIDEO_SUFFIXES:
        raise ValueError(f"{source}: unsupported video type, expected one of {VIDEO_SUFFIXES} or a frame folder")
    if source.stat().st_size == 0:
        raise ValueError(f"{source}: empty file (0 bytes): expected a video ({'/'.join(VIDEO_SUFFIXES)})")
    capture = cv2.VideoCapture(str(source))
    try:
        if not capture.isOpened():
            raise ValueError(f"{source}: cannot open as a video (corrupt or unsupported codec)")
        fps = capture.get(cv2.CAP_PROP_FPS)
        yield _video_frames(source, count, capture), (float(fps) if fps and fps > 0 else None)
    finally:
        capture.release()


def clip_shape(video: str | os.PathLike, count_frames: bool = False) -> tuple[int, int, int]:
    """(frames, height, width px) of a video file or a frame folder (its first frame's size); ValueError naming it
    when unreadable. A video's frame count is its container's estimate (no decoding; may be 0 or off), or with
    ``count_frames`` the frames it really yields."""
    video = Path(video)
    if video.is_dir():
        files = frame_files(video)
        first = cv2.imread(str(files[0])) if files else None
        if first is None:
            raise ValueError(f"{video}: no readable png/jpg frame in the folder")
        return len(files), first.shape[0], first.shape[1]
    capture = cv2.VideoCapture(str(video))
    try:
        if not capture.isOpened():
            raise ValueError(f"{video}: cannot open as a video (corrupt or unsupported codec)")
        size = int(capture.get(cv2.CAP_PROP_FRAME_HEIGHT)), int(capture.get(cv2.CAP_PROP_FRAME_WIDTH))
        if not count_frames:
            return int(capture.get(cv2.CAP_PROP_FRAME_COUNT)), *size
        count = 0
        while capture.grab():
            count += 1
        return count, *size
    finally:
        capture.release()


def read_frames(source: str | os.PathLike, count: int) -> tuple[np.ndarray, float | None]:
    """Decode the first ``count`` frames of ``source`` -> ((count,H,W,3) uint8 RGB, fps or None).

    A folder's frames are checked (type by their first bytes, then size) before they are
    decoded; grey and 16-bit frames are converted, frames with transparent pixels refused.
    Frames smaller than ``MIN_FRAME_SIDE_PX`` on a side are refused.
    Raises ValueError naming the file when it cannot be read or holds fewer frames.
    """
    with _decoded(source, count) as (frames, fps):
        return np.stack(list(frames)), fps


@dataclass(frozen=True)
class Clip:
    """The clip at its working size: ``frames (T,H,W,3)`` float32 RGB in [0, 1], ``fps`` (None: not known), and the
    source's ``(H, W)`` px."""

    frames: np.ndarray
    fps: float | None
    source_size: tuple[int, int]


def read_clip(source: str | os.PathLike, count: int, max_size: int) -> Clip:
    """The first ``count`` frames of ``source`` brought to the working size (long side at most ``max_size`` px, area
    averaging) as they are decoded: the clip is held once, at the working size, whatever the source's (the checks of
    :func:`read_frames`; the same values as ``resize_stack(read_frames(...)) / 255``)."""
    with _decoded(source, count) as (frames, fps):
        first = next(frames)  # the iterator refuses a clip without frames before it would stop
        source_size = (int(first.shape[0]), int(first.shape[1]))
        size = working_size(*source_size, max_size)
        out = np.empty((count, *size, 3), np.float32)
        for t, image in enumerate(itertools.chain([first], frames)):
            out[t] = resize_stack(image[None], size)[0].astype(np.float32) / 255.0
    return Clip(out, fps, source_size)


def write_mp4(path: str | os.PathLike, frames, fps: float) -> None:
    """Write frames (H,W) grey or (H,W,3) RGB in [0,1] (a (T,...) array, or any sequence of them, read one at a
    time) as an mp4v MP4, atomically.

    (OpenCV here writes mp4v, MJPG and FFV1, not H.264; mp4v plays in VLC, Blender and ffmpeg.)
    """
    from wildsmoke.io.atomic import atomic_path

    height, width = np.shape(frames[0])[:2]
    with atomic_path(path) as tmp:
        target = tmp.with_suffix(".mp4")  # OpenCV picks the container from the suffix
        writer = cv2.VideoWriter(str(target), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (width, height))
        if not writer.isOpened():
            raise ValueError(f"{path}: OpenCV cannot open an mp4v writer")
        try:
            for frame in frames:
                frame = np.asarray(frame, np.float32)
                if frame.ndim == 2:
                    frame = np.repeat(frame[..., None], 3, axis=-1)
                writer.write(np.ascontiguousarray((np.clip(frame, 0.0, 1.0) * 255 + 0.5).astype(np.uint8)[..., ::-1]))
        finally:
            writer.release()
        os.replace(target, tmp)


@dataclass(frozen=True)
class IngestConfig:
    """The ingest stage's settings (``ingest:`` in the config)."""

    max_size: int = setting(512, "long side of the working size (never upscaled)", unit="px", minimum=16, maximum=4096)
    folder_fps: float = setting(
        24.0, "frame rate of a frame folder (a video file carries its own)", unit="1/s", exclusive_minimum=0.0
    )

    def __post_init__(self):
        check_settings(self)
