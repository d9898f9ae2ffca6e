"""Reading the input clip: a video file (mp4/avi/mov) or a folder of png/jpg frames."""

import os
from pathlib import Path

import cv2
import numpy as np

VIDEO_SUFFIXES = (".mp4", ".avi", ".mov")
FRAME_SUFFIXES = (".png", ".jpg", ".jpeg")


def frame_files(folder: str | os.PathLike) -> list[Path]:
    """The frame images of a folder, in name order."""
    folder = Path(folder)
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in FRAME_SUFFIXES)


def read_frames(source: str | os.PathLike, count: int) -> tuple[np.ndarray, float | None]:
    """Decode the first ``count`` frames of ``source`` -> ((count,H,W,3) uint8 RGB, fps or None).

    Raises ValueError naming the file when it cannot be read or holds fewer frames.
    """
    source = Path(source)
    if not source.exists():
        raise ValueError(f"{source}: no such video file or frame folder")
    if source.is_dir():
        files = frame_files(source)
        if len(files) < count:
            raise ValueError(
                f"{source}: holds {len(files)} frames ({'/'.join(FRAME_SUFFIXES)}), "
                f"expected at least frames.total = {count}"
            )
        frames = []
        for file in files[:count]:
            image = cv2.imread(str(file), cv2.IMREAD_COLOR)
            if image is None:
                raise ValueError(f"{file}: cannot decode as an image")
            if frames and image.shape != frames[0].shape:
                raise ValueError(f"{file}: size {image.shape[:2]} differs from the first frame's {frames[0].shape[:2]}")
            frames.append(image[..., ::-1])
        return np.stack(frames), None
    if source.suffix.lower() not in VIDEO_SUFFIXES:
        raise ValueError(f"{source}: unsupported video type, expected one of {VIDEO_SUFFIXES} or a frame folder")
    capture = cv2.VideoCapture(str(source))
    try:
        if not capture.isOpened():
            raise ValueError(f"{source}: cannot open as a video (corrupt or unsupported codec)")
        fps = capture.get(cv2.CAP_PROP_FPS)
        frames = []
        while len(frames) < count:
            ok, image = capture.read()
            if not ok:
                break
            frames.append(image[..., ::-1])
    finally:
        capture.release()
    if len(frames) == 0:
        raise ValueError(f"{source}: no frame could be decoded (corrupt or unsupported codec)")
    if len(frames) < count:
        raise ValueError(f"{source}: decoded {len(frames)} frames, expected at least frames.total = {count}")
    return np.stack(frames), (float(fps) if fps and fps > 0 else None)


def write_mp4(path: str | os.PathLike, frames: np.ndarray, fps: float) -> None:
    """Write (T,H,W) grey or (T,H,W,3) RGB frames in [0,1] as an mp4v MP4, atomically.

    (OpenCV here writes mp4v, MJPG and FFV1, not H.264; mp4v plays in VLC, Blender and ffmpeg.)
    """
    from wildsmoke.io.atomic import atomic_path

    frames = np.asarray(frames, np.float32)
    if frames.ndim == 3:
        frames = np.repeat(frames[..., None], 3, axis=-1)
    height, width = frames.shape[1:3]
    with atomic_path(path) as tmp:
        target = tmp.with_suffix(".mp4")  # OpenCV picks the container from the suffix
        writer = cv2.VideoWriter(str(target), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (width, height))
        if not writer.isOpened():
            raise ValueError(f"{path}: OpenCV cannot open an mp4v writer")
        try:
            for frame in frames:
                writer.write(np.ascontiguousarray((np.clip(frame, 0.0, 1.0) * 255 + 0.5).astype(np.uint8)[..., ::-1]))
        finally:
            writer.release()
        os.replace(target, tmp)
