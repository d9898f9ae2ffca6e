"""The scene's folder of SV4D 2.0 outputs (``views:``), checked before any video is decoded.

SV4D 2.0's ``simple_video_sample_4d2.py`` writes ``{clip_start:06d}_v001.mp4 ... _v00V.mp4``
(README "Views"): one video a generated view, in ``views.offsets`` order, for every clip of
``views.clip_length`` frames, neighbouring clips sharing one frame. ``v000``, the input view,
is allowed and not read.
"""

import os
import re
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

from wildsmoke.io.listing import LISTED, few
from wildsmoke.io.video import MIN_FRAME_SIDE_PX, read_frames

SV4D_NAME = re.compile(r"^(\d{6})_v(\d{3})\.mp4$")
INPUT_VIEW = 0  # v000: the conditioning (input) view, not one of the generated offsets


def sv4d_name(first: int, view: int) -> str:
    """The file name SV4D gives view ``view`` (1-based) of the clip starting at frame ``first``."""
    return f"{first:06d}_v{view:03d}.mp4"


def _probe(path: Path, frames: int) -> None:
    """Open ``path``, decode its first frame only: square, large enough, at least ``frames`` long."""
    if path.stat().st_size == 0:
        raise ValueError(f"{path}: empty file (0 bytes): expected an SV4D mp4 video")
    capture = cv2.VideoCapture(str(path))
    try:
        if not capture.isOpened():
            raise ValueError(f"{path}: cannot open as a video (corrupt or unsupported codec): expected an SV4D mp4")
        ok, image = capture.read()
        if not ok:
            raise ValueError(f"{path}: no frame could be decoded (corrupt or unsupported codec): expected an SV4D mp4")
        reported = int(capture.get(cv2.CAP_PROP_FRAME_COUNT))
    finally:
        capture.release()
    height, width = image.shape[:2]
    if height != width:
        raise ValueError(f"{path}: frames are {width}x{height} px (WxH): expected square SV4D frames (576x576)")
    if height < MIN_FRAME_SIDE_PX:
        raise ValueError(f"{path}: frames are {width}x{height} px: expected at least {MIN_FRAME_SIDE_PX} px a side")
    if 0 < reported < frames:  # the container's count; 0 where it does not say (then decoding checks it)
        raise ValueError(f"{path}: holds {reported} frames, expected at least {frames} (its clip's length; SV4D 2.0 writes 21)")


def sv4d_files(folder: str | os.PathLike, clips: list[tuple[int, int]], offsets: tuple[float, ...]) -> dict[int, list[Path]]:
    """Every SV4D video the import needs -> {clip start: [path per offset, in ``offsets`` order]}.

    clips: ``(first, last)`` frames (``wildsmoke.views.schedule.clips``); offsets: ``views.offsets`` (deg),
    view ``v{i:03d}`` generated at ``offsets[i-1]``. Checked before any video is decoded: the
    folder exists; no expected file is missing; no file of SV4D's naming is there that the
    clips and offsets do not expect (a view past ``len(offsets)``, a clip start off the clips'
    grid); each video opens, its first frame decodes, is square, and its container holds at
    least its clip's frames. Raises ValueError naming the folder or file, what is wrong and
    what was expected.
    """
    folder = Path(folder)
    if not folder.is_dir():
        kind = "a file" if folder.exists() else "no such folder"
        raise ValueError(
            f"{folder}: {kind}, not a folder: expected the folder of SV4D videos "
            f"{{clip_start:06d}}_v001.mp4 ... (views: in the scene)"
        )
    views = len(offsets)
    starts = [first for first, _ in clips]
    expected = {sv4d_name(first, v) for first in starts for v in range(1, views + 1)}
    found = {p.name: SV4D_NAME.match(p.name) for p in folder.iterdir()}
    found = {name: match for name, match in found.items() if match}
    grid = ", ".join(str(s) for s in starts[:LISTED]) + (", ..." if len(starts) > LISTED else "")
    step = starts[1] if len(starts) > 1 else 0  # clip length - 1: the starts' spacing
    missing = sorted(expected - set(found))
    if missing:
        first, view = int(missing[0][:6]), int(missing[0][8:11])
        what = f"{missing[0]} is the view at {offsets[view - 1]:+g} deg of the clip starting at frame {first}"
        have = sorted({int(m.group(1)) for m in found.values()})
        seen = f"; the folder has clips starting at {few([str(s) for s in have])}" if have else "; the folder has no SV4D video"
        raise ValueError(
            f"{folder}: missing {len(missing)} of {len(expected)} SV4D videos, first {few(missing)}: expected "
            f"v001..v{views:03d} (one per views.offsets = {list(offsets)}) for each clip starting at frame {grid} "
            f"(clips overlap by one frame); {what}{seen}"
        )
    extra = []
    for name, match in sorted(found.items()):
        first, view = int(match.group(1)), int(match.group(2))
        if name in expected or view == INPUT_VIEW:
            continue
        if view > views:
            extra.append(f"{name} (view {view}, but views.offsets has {views} azimuths {list(offsets)})")
        elif step and first % step:
            extra.append(f"{name} (no clip starts at frame {first}; clips start at {grid})")
    if extra:
        raise ValueError(
            f"{folder}: unexpected SV4D videos: {few(extra)}: expected one video per offset of "
            f"views.offsets, v001..v{views:03d}, for each clip (generate the views with the same offsets)"
        )
    out = {}
    for first, last in clips:
        paths = [folder / sv4d_name(first, v) for v in range(1, views + 1)]
        for path in paths:
            _probe(path, last - first + 1)
        out[first] = paths
    return out


def sv4d_clips(
    folder: str | os.PathLike, clips: list[tuple[int, int]], offsets: tuple[float, ...]
) -> Callable[[int, int], dict[float, np.ndarray]]:
    """``clip_videos`` for :func:`wildsmoke.views.sv4d.import_clips`, every file checked first (:func:`sv4d_files`).

    ``clip_videos(first, last)`` decodes the clip starting at ``first``: ``{offset: (last - first + 1, h, w, 3)}``
    RGB float32 in [0, 1].
    """
    files = sv4d_files(folder, clips, offsets)

    def clip_videos(first: int, last: int) -> dict[float, np.ndarray]:
        decoded = {offset: read_frames(path, last - first + 1)[0] for offset, path in zip(offsets, files[first])}
        return {offset: frames.astype(np.float32) / 255.0 for offset, frames in decoded.items()}

    return clip_videos
