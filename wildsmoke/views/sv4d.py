"""SV4D 2.0 import: the views an external SV4D run made, brought to the working size and grey."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from wildsmoke.core.imaging import radiance_per_opacity, resize_stack, to_gray
from wildsmoke.views.schedule import Views, ViewsConfig, clips, orbit_pose

# SV4D import: (1 - smoke colour) is floored here before dividing; a colour this close to the
# white background (within 2%) cannot be told from it, and opacity is underestimated there.
MIN_COLOUR_CONTRAST = 0.02

# SV4D azimuths (deg) closer than this to a wanted offset are taken as that offset.
AZIMUTH_TOLERANCE_DEG = 0.5


# ---------------------------------------------------------------------------------------------
# SV4D 2.0 import
# ---------------------------------------------------------------------------------------------
def import_sv4d(
    videos: dict[float, np.ndarray],
    working_size: tuple[int, int],
    offsets: tuple[float, ...] = ViewsConfig.offsets,
    smoke_colour: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """SV4D 2.0 clips on white -> premultiplied smoke on black at the working size.

    videos: azimuth (deg, relative to the input view) -> float RGB frames (t,576,576,3) in [0,1]
    (any square size is accepted);
    every azimuth of ``offsets`` must be present (within 0.5 deg; others are ignored), else
    ValueError naming the missing ones. working_size: (H, W) px. Returns (images, alpha), each
    (t, V, H, W) float32 in [0,1], views in the order of ``offsets``.

    Model: grey observed = 1 * (1 - a) + r over a white background. Assumption separating a and
    r: the smoke has one colour c (radiance per unit opacity, ``smoke_colour``), so r = c a and
    a = (1 - observed) / (1 - c). c = 0 (the default) is dark smoke: a = 1 - observed, r = 0; for
    grey smoke pass the conditioning frame's colour, sum(smoke) / sum(alpha). Colours within 2%
    of white are floored at 1 - c = 0.02 (opacity then underestimated).

    Geometry: SV4D sees the centre-cropped square of the working frame (side min(H, W)); its
    576x576 output is resized (area) to that square and placed at the centre of an (H, W) canvas;
    the strips outside the square were never seen and are set to no smoke (alpha 0).
    """
    height, width = working_size
    missing = [o for o in offsets if not any(abs(o - a) <= AZIMUTH_TOLERANCE_DEG for a in videos)]
    if missing:
        raise ValueError(f"import_sv4d: no SV4D video for azimuths {missing} deg (have {sorted(videos)})")
    if not 0.0 <= smoke_colour <= 1.0:
        raise ValueError(f"import_sv4d: smoke_colour = {smoke_colour}: expected in [0, 1]")
    chosen = [min(videos, key=lambda a: abs(a - o)) for o in offsets]
    lengths = {np.shape(videos[a])[0] for a in chosen}
    if len(lengths) != 1:
        raise ValueError(f"import_sv4d: clips of {sorted(lengths)} frames: expected one length for all views")
    side = min(height, width)
    top, left = (height - side) // 2, (width - side) // 2
    contrast = max(1.0 - smoke_colour, MIN_COLOUR_CONTRAST)
    views_a, views_r = [], []
    for a in chosen:
        frames = np.asarray(videos[a], np.float32)
        if frames.ndim != 4 or frames.shape[-1] != 3 or frames.shape[1] != frames.shape[2]:
            raise ValueError(f"import_sv4d: azimuth {a}: frames {frames.shape}: expected square (t, S, S, 3) RGB")
        opacity = np.clip((1.0 - to_gray(np.clip(frames, 0.0, 1.0))) / contrast, 0.0, 1.0)
        square = resize_stack(opacity, (side, side))
        canvas = np.zeros((len(frames), height, width), np.float32)
        canvas[:, top : top + side, left : left + side] = np.clip(square, 0.0, 1.0)
        views_a.append(canvas)
        views_r.append(smoke_colour * canvas)
    return np.stack(views_r, axis=1), np.stack(views_a, axis=1)


def import_clips(
    smoke: np.ndarray,
    alpha: np.ndarray,
    c2w: np.ndarray,
    points: np.ndarray,
    config: ViewsConfig,
    clip_videos: Callable[[int, int], dict[float, np.ndarray]],
) -> Views:
    """Every frame's views from SV4D 2.0 clips, on the cameras the built-in views would use.

    smoke, alpha (T,H,W) the extracted smoke; c2w (T,4,4); points (N,3) (the orbit's centre is
    their mean). ``clip_videos(first, last)`` gives that clip's frames at each offset of
    ``config.offsets``, ``{offset: (last - first + 1, h, w, 3)}`` RGB in [0, 1] (the caller decodes
    them). Each clip's smoke colour is the radiance per unit opacity of its first frame.
    """
    total, height, width = smoke.shape
    images = np.zeros((total, len(config.offsets), height, width), np.float32)
    opacity = np.zeros_like(images)
    for first, last in clips(total, config.clip_length):
        colour = radiance_per_opacity(smoke[first], alpha[first])
        images[first : last + 1], opacity[first : last + 1] = import_sv4d(
            clip_videos(first, last), (height, width), config.offsets, smoke_colour=colour
        )
    centre = points.mean(axis=0)
    cameras = np.stack([[orbit_pose(c2w[t], centre, a, config.elevation_deg) for a in config.offsets] for t in range(total)])
    return Views(images, opacity, cameras, np.asarray(config.offsets, np.float32))
