"""The reference mask: a given mask fitted to the working size, or GrabCut from a box."""

import cv2
import numpy as np


def fit_reference_mask(mask: np.ndarray, source_size: tuple[int, int], working: tuple[int, int], name: str) -> np.ndarray:
    """Check a (h,w) bool mask against the source or working size (H,W) and resize it to ``working``.

    Raises ValueError naming ``name`` when its size matches neither or it holds no smoke.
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
    return mask


def grabcut_mask(frame: np.ndarray, box: tuple[float, float, float, float], iterations: int, name: str) -> np.ndarray:
    """GrabCut segmentation of the smoke inside ``box`` = [x0, y0, x1, y1] (pixels of ``frame``).

    frame: (H,W,3) float RGB in [0,1]. Returns (H,W) bool. Raises ValueError for a box outside
    the frame or a segmentation that finds nothing.
    """
    height, width = frame.shape[:2]
    x0, y0, x1, y1 = (int(round(v)) for v in box)
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, width), min(y1, height)
    if x1 - x0 < 2 or y1 - y0 < 2:
        raise ValueError(f"{name}: box {list(box)} leaves no area inside the {width}x{height} frame")
    image = (np.clip(frame, 0, 1) * 255).astype(np.uint8)[..., ::-1].copy()
    labels = np.zeros((height, width), np.uint8)
    background_model = np.zeros((1, 65), np.float64)
    foreground_model = np.zeros((1, 65), np.float64)
    cv2.grabCut(image, labels, (x0, y0, x1 - x0, y1 - y0), background_model, foreground_model,
                iterations, cv2.GC_INIT_WITH_RECT)
    mask = (labels == cv2.GC_FGD) | (labels == cv2.GC_PR_FGD)
    if not mask.any():
        raise ValueError(f"{name}: GrabCut found no smoke inside box {list(box)}")
    return mask
