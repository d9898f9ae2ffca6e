"""Small image operations shared by the stages. Pure numpy/OpenCV, no file I/O."""

import cv2
import numpy as np

# ITU-R BT.601 luma weights for RGB -> grey.
LUMA_WEIGHTS = np.array([0.299, 0.587, 0.114], np.float32)
# A soft smoke mask (f_g(M), as masks.h5 holds it) above this is smoke.
SMOKE_MASK_LEVEL = 0.5
# Total opacity below which premultiplied smoke has no colour to measure (radiance_per_opacity's floor).
OPACITY_MASS_FLOOR = 1e-6


def working_size(height: int, width: int, max_size: int) -> tuple[int, int]:
    """(H, W) scaled so the long side is at most ``max_size`` px, aspect kept, never upscaled."""
    scale = min(1.0, max_size / max(height, width))
    return max(1, round(height * scale)), max(1, round(width * scale))


def resize_stack(images: np.ndarray, size: tuple[int, int], nearest: bool = False) -> np.ndarray:
    """Resize (T,H,W[,C]) to (T,*size[,C]); area averaging when shrinking, unless ``nearest``."""
    height, width = size
    if images.shape[1:3] == (height, width):
        return images
    shrink = height < images.shape[1]
    interpolation = cv2.INTER_NEAREST if nearest else (cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)
    return np.stack([cv2.resize(im, (width, height), interpolation=interpolation) for im in images])


def disk(radius_px: float) -> np.ndarray:
    """Elliptic structuring element (uint8) of ``radius_px`` rounded to whole pixels, at least 0."""
    r = max(int(round(radius_px)), 0)
    return cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))


def to_gray(images: np.ndarray) -> np.ndarray:
    """(..., 3) RGB -> (...) luma, same dtype range."""
    return images @ LUMA_WEIGHTS


class DisFlow:
    """DIS optical flow between frames of one clip, cached per pair.

    ``frames (T,H,W,3)`` RGB in [0,1]; ``flow(a, b)`` is the ``(H,W,2)`` float32 displacement in
    pixels that takes a pixel of frame ``a`` to where it is in frame ``b``. The cache holds up
    to ``cache_pairs`` pairs; when full, the pair computed first is dropped.
    """

    def __init__(self, frames: np.ndarray, cache_pairs: int):
        self._gray = [np.ascontiguousarray((f.mean(axis=2) * 255.0).round().astype(np.uint8)) for f in frames]
        self._dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
        self._cache: dict[tuple[int, int], np.ndarray] = {}
        self._cache_pairs = cache_pairs

    def __call__(self, a: int, b: int) -> np.ndarray:
        if (a, b) not in self._cache:
            if len(self._cache) >= self._cache_pairs:
                del self._cache[next(iter(self._cache))]
            self._cache[(a, b)] = self._dis.calc(self._gray[a], self._gray[b], None)
        return self._cache[(a, b)]


def radiance_per_opacity(smoke: np.ndarray, alpha: np.ndarray) -> float:
    """The grey of premultiplied smoke (any shape) over its opacity ``alpha`` (same shape): radiance per unit opacity."""
    return float(smoke.sum() / max(float(alpha.sum()), OPACITY_MASS_FLOOR))
