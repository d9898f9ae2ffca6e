"""Pictures a person would rather look at: frame strips, mask overlays, loss curves.

Pure numpy/OpenCV: functions return float RGB images in [0, 1]; the caller writes them.
"""

import cv2
import numpy as np

STRIP_FRAMES = 6
OVERLAY_COLOUR = np.array([1.0, 0.2, 0.1], np.float32)  # mask tint, RGB
OVERLAY_STRENGTH = 0.5
CURVE_SIZE = (240, 480)  # (H, W) px
CURVE_MARGIN = 20  # px
# log10 of values at or below this floor is taken at the floor (losses can reach 0).
CURVE_LOG_FLOOR = 1e-12


def pick_frames(count: int, wanted: int = STRIP_FRAMES) -> np.ndarray:
    """Indices of up to ``wanted`` frames spread evenly over ``count``."""
    return np.unique(np.linspace(0, count - 1, min(wanted, count)).round().astype(int))


def as_rgb(images: np.ndarray) -> np.ndarray:
    """(T,H,W) grey or (T,H,W,3) RGB -> (T,H,W,3) float32, clipped to [0, 1]."""
    images = np.nan_to_num(np.asarray(images, np.float32))
    if images.ndim == 3:
        images = np.repeat(images[..., None], 3, axis=-1)
    return np.clip(images, 0.0, 1.0)


def strip(rows: list[np.ndarray], wanted: int = STRIP_FRAMES) -> np.ndarray:
    """One row per stack (T,H,W[,3]) of equal shape, ``wanted`` frames spread over T."""
    index = pick_frames(len(rows[0]), wanted)  # picked before the float copy: a preview never copies the clip
    return np.concatenate([np.concatenate(list(as_rgb(np.asarray(r)[index])), axis=1) for r in rows], axis=0)


def overlay(frames: np.ndarray, masks: np.ndarray) -> np.ndarray:
    """Frames (T,H,W,3) tinted where masks (T,H,W) in [0,1] mark smoke."""
    weight = OVERLAY_STRENGTH * np.clip(masks, 0.0, 1.0)[..., None]
    return as_rgb(frames) * (1.0 - weight) + OVERLAY_COLOUR * weight


def curve(values: list[float]) -> np.ndarray:
    """A line plot of ``values`` (>= 0, e.g. losses; drawn on a log10 scale) on white, (H,W,3).

    Negative values are an error: they would all sit on the floor of the log scale (a caller
    that takes the log itself draws a flat line).
    """
    height, width = CURVE_SIZE
    image = np.full((height, width, 3), 255, np.uint8)
    raw = np.asarray(values, np.float64)
    if (raw < 0).any():
        raise ValueError(f"curve: values must be >= 0 (it takes the log10 itself), got a minimum of {raw.min():.3g}")
    logs = np.log10(np.maximum(raw, CURVE_LOG_FLOOR))
    if len(logs) >= 2:
        span = max(logs.max() - logs.min(), CURVE_LOG_FLOOR)
        x = CURVE_MARGIN + np.arange(len(logs)) / (len(logs) - 1) * (width - 2 * CURVE_MARGIN)
        y = CURVE_MARGIN + (logs.max() - logs) / span * (height - 2 * CURVE_MARGIN)
        points = np.stack([x, y], axis=1).round().astype(np.int32)
        cv2.polylines(image, [points], False, (40, 40, 200), 1, cv2.LINE_AA)
        for text, row in ((f"{values[0]:.3g}", CURVE_MARGIN), (f"{values[-1]:.3g}", height - 6)):
            cv2.putText(image, text, (2, row), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (0, 0, 0), 1, cv2.LINE_AA)
    return image.astype(np.float32) / 255.0


def letterbox(images: np.ndarray, height: int, width: int) -> np.ndarray:
    """(T,h,w) grey images scaled to fit (height, width), aspect kept, centred on black."""
    images = np.asarray(images, np.float32)
    scale = min(height / images.shape[1], width / images.shape[2])
    h, w = max(1, round(images.shape[1] * scale)), max(1, round(images.shape[2] * scale))
    out = np.zeros((len(images), height, width), np.float32)
    top, left = (height - h) // 2, (width - w) // 2
    for i, image in enumerate(images):
        out[i, top : top + h, left : left + w] = cv2.resize(image, (w, h), interpolation=cv2.INTER_LINEAR)
    return out
