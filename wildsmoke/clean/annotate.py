"""The reference mask: a given mask fitted to the working size, or GrabCut from a box."""

import math
from dataclasses import dataclass

import cv2
import numpy as np

from wildsmoke.settings import check_settings, setting

# Largest fraction of the frame a reference mask may mark as smoke. The propagation learns the
# smoke against the background of the reference frame and the builtin cameras match that
# background: with almost none left both have nothing to work from (a whole-frame mask gave
# masks of 1.0 everywhere and a silent static-camera fallback). A mask this full is a mistake
# far more often than a scene: an inverted mask, a white image, a photo or an anti-aliased
# drawing saved as the mask (nonzero = smoke). 99% leaves 1% of the frame as background, about
# 1,500 px at 512x288: fewer than the propagation samples from one frame.
MAX_REFERENCE_FRACTION = 0.99
# GrabCut needs a box of at least this many pixels a side at the working size.
MIN_BOX_PX = 2


def fit_reference_mask(
    mask: np.ndarray,
    source_size: tuple[int, int],
    working: tuple[int, int],
    name: str,
    max_fraction: float | None = MAX_REFERENCE_FRACTION,
) -> np.ndarray:
    """Check a (h,w) bool mask against the source or working size (H,W) and resize it to ``working``.

    Raises ValueError naming ``name`` when its size matches neither, it holds no smoke, or it
    marks more than ``max_fraction`` of the frame (None: no limit, for imported per-frame masks,
    where smoke may fill the view).
    """
    if mask.shape not in (tuple(source_size), tuple(working)):
        raise ValueError(
            f"{name}: mask is {mask.shape[1]}x{mask.shape[0]} (WxH), expected the video's "
            f"{source_size[1]}x{source_size[0]} or the working size {working[1]}x{working[0]}"
        )
    if mask.shape != tuple(working):
        mask = cv2.resize(mask.astype(np.uint8), (working[1], working[0]), interpolation=cv2.INTER_NEAREST) > 0
    if not mask.any():
        raise ValueError(f"{name}: the reference mask marks no smoke (all zero); expected nonzero pixels on the smoke")
    fraction = float(mask.mean())
    if max_fraction is not None and fraction > max_fraction:
        what = "the whole frame (every pixel nonzero)" if mask.all() else f"{fraction:.1%} of the frame"
        raise ValueError(
            f"{name}: the reference mask marks {what} as smoke; expected smoke against background, at most "
            f"{max_fraction:.0%} of the frame (nonzero = smoke: is the mask inverted, or an image rather than a mask?)"
        )
    return mask


def working_box(
    box, source_size: tuple[int, int], working: tuple[int, int], name: str
) -> tuple[tuple[int, int, int, int], str | None]:
    """The user's box [x0, y0, x1, y1] in source pixels -> the box in pixels of the working size.

    source_size, working: (H,W). The box is scaled by the working width / source width (the
    ingest's resize), rounded and cut to the frame, as :func:`grabcut_mask` would. Returns
    (x0, y0, x1, y1) ints and a note when the box was cut, else None. Raises ValueError naming
    ``name`` with the user's numbers and the source size when the box lies outside the frame,
    covers all of it (GrabCut needs background) or shrinks below MIN_BOX_PX at the working size.
    """
    src_h, src_w = (int(v) for v in source_size)
    height, width = (int(v) for v in working)
    box = [float(v) for v in box]
    shown = "[" + ", ".join(f"{v:g}" for v in box) + "]"
    x0, y0, x1, y1 = box
    frame = f"the video's {src_w}x{src_h} frame (source pixels, WxH)"
    expected = f"expected 0 <= x0 < x1 <= {src_w} and 0 <= y0 < y1 <= {src_h}"
    if x1 <= 0 or y1 <= 0 or x0 >= src_w or y0 >= src_h:
        raise ValueError(f"{name} = {shown}: lies outside {frame}; {expected}")
    note = None
    if x0 < 0 or y0 < 0 or x1 > src_w or y1 > src_h:
        cut = [max(x0, 0), max(y0, 0), min(x1, src_w), min(y1, src_h)]
        note = f"{name} = {shown} reaches outside {frame}: cut to [{', '.join(f'{v:g}' for v in cut)}]"
    scale = width / src_w
    c0, r0, c1, r1 = (int(round(v * scale)) for v in box)
    c0, r0, c1, r1 = max(c0, 0), max(r0, 0), min(c1, width), min(r1, height)
    if c1 - c0 < MIN_BOX_PX or r1 - r0 < MIN_BOX_PX:
        side = math.ceil(MIN_BOX_PX / scale)
        raise ValueError(
            f"{name} = {shown}: only {max(c1 - c0, 0)}x{max(r1 - r0, 0)} px at the working size "
            f"{width}x{height} ({frame} scaled by {scale:.3g}); expected a box at least "
            f"{side} source pixels a side, inside the frame: {expected}"
        )
    if (c0, r0, c1, r1) == (0, 0, width, height):
        raise ValueError(
            f"{name} = {shown}: covers all of {frame}; expected a box around the smoke with "
            f"background outside it (GrabCut learns the background there)"
        )
    return (c0, r0, c1, r1), note


def grabcut_mask(frame: np.ndarray, box: tuple[float, float, float, float], iterations: int, name: str) -> np.ndarray:
    """GrabCut segmentation of the smoke inside ``box`` = [x0, y0, x1, y1] (pixels of ``frame``).

    frame: (H,W,3) float RGB in [0,1]. Returns (H,W) bool. Raises ValueError for a box outside
    the frame or a segmentation that finds nothing.
    """
    height, width = frame.shape[:2]
    x0, y0, x1, y1 = (int(round(v)) for v in box)
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, width), min(y1, height)
    if x1 - x0 < MIN_BOX_PX or y1 - y0 < MIN_BOX_PX:
        raise ValueError(f"{name}: box {list(box)} leaves no area inside the {width}x{height} frame")
    if (x0, y0, x1, y1) == (0, 0, width, height):
        raise ValueError(
            f"{name}: box {list(box)} covers the whole {width}x{height} frame; expected background "
            f"outside it (GrabCut learns the background there)"
        )
    image = (np.clip(frame, 0, 1) * 255).astype(np.uint8)[..., ::-1].copy()
    labels = np.zeros((height, width), np.uint8)
    background_model = np.zeros((1, 65), np.float64)
    foreground_model = np.zeros((1, 65), np.float64)
    cv2.grabCut(image, labels, (x0, y0, x1 - x0, y1 - y0), background_model, foreground_model, iterations, cv2.GC_INIT_WITH_RECT)
    mask = (labels == cv2.GC_FGD) | (labels == cv2.GC_PR_FGD)
    if not mask.any():
        raise ValueError(
            f"{name}: GrabCut found no smoke inside it (the reference frame at the working size "
            f"{width}x{height}); expected a box around smoke that the reference frame shows, or a reference_mask"
        )
    return mask


@dataclass(frozen=True)
class AnnotateConfig:
    """The annotate stage's settings (``annotate:`` in the config)."""

    grabcut_iterations: int = setting(5, "GrabCut iterations for a box prompt", minimum=1, maximum=50)

    def __post_init__(self):
        check_settings(self)
