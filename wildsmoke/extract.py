"""Clean-smoke extraction (paper Sec. 3.1c). Pure numpy, no file I/O.

Light smoke follows the haze model ``I = I_clean (1 - S) + A S`` (with a grey smoke whose
shade may stray from ``A``'s); dense smoke hides the background, so the masked frame is the
smoke itself.
"""

import cv2
import numpy as np

from wildsmoke.imaging import to_gray

# Ridge added to the per-pixel 2x2 normal equations of (S, m). Where the background matches
# the smoke's grey (I_clean = a) the data cannot tell S from m; the ridge then pulls both
# towards 0 (at a typical contrast of 0.1 the bias is about 1e-3 / 0.1 = 1%) and keeps the
# determinant at least NORMAL_RIDGE^2 (the normal matrix is positive semi-definite before it).
NORMAL_RIDGE = 1e-3


def light_smoke(
    frames: np.ndarray, background: np.ndarray, atmospheric_light: np.ndarray, soft_masks: np.ndarray,
    colour_prior: float, window_sigma_px: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Invert the haze model for light smoke, per pixel.

    frames, background: (T,H,W,3) RGB in [0,1]; atmospheric_light: (3,) RGB; soft_masks: (T,H,W)
    f_g(M) in [0,1]. The model is ``I = I_clean (1 - S) + m`` with ``m`` the smoke's premultiplied
    grey radiance: the paper's ``S = 1 - (I - A)/(I_clean - A)``, radiance ``A S``, with the
    smoke's colour free to stray from ``a`` (the grey of ``A``, the mean of its channels) at a
    cost ``colour_prior * (m - a S)^2`` (self-shadowed smoke is darker than its lit top). Per
    pixel, ``(S, m)`` is the least-squares solution over the three channels of the pixels
    around it (Gaussian weights of sigma ``window_sigma_px``; 0 = the pixel alone: the video's
    noise over the contrast ``I_clean - a`` then reaches S unfiltered) plus that prior;
    ``colour_prior -> inf`` is the paper's model with a grey ``A``. Returns (radiance ``m``
    (T,H,W) in [0, S], opacity ``S`` (T,H,W) in [0, 1]), zero outside the masks.
    """
    if not colour_prior >= 0.0:
        raise ValueError(f"light_smoke: colour_prior must be >= 0, got {colour_prior}")
    if not window_sigma_px >= 0.0:
        raise ValueError(f"light_smoke: window_sigma_px must be >= 0, got {window_sigma_px}")

    def window(x: np.ndarray) -> np.ndarray:
        return cv2.GaussianBlur(x, (0, 0), window_sigma_px) if window_sigma_px > 0 else x

    grey = float(np.mean(atmospheric_light))
    radiance = np.zeros(frames.shape[:3], np.float32)
    opacity = np.zeros(frames.shape[:3], np.float32)
    for t in range(len(frames)):
        clean = background[t].astype(np.float32)
        difference = frames[t].astype(np.float32) - clean
        a11 = window((clean**2).sum(axis=-1)) + colour_prior * grey**2 + NORMAL_RIDGE
        a12 = -window(clean.sum(axis=-1)) - colour_prior * grey
        a22 = 3.0 + colour_prior + NORMAL_RIDGE
        b1 = -window((difference * clean).sum(axis=-1))
        b2 = window(difference.sum(axis=-1))
        determinant = np.maximum(a11 * a22 - a12**2, NORMAL_RIDGE**2)
        s = np.clip((a22 * b1 - a12 * b2) / determinant, 0.0, 1.0)
        m = np.clip((a11 * b2 - a12 * b1) / determinant, 0.0, s)
        opacity[t] = s * soft_masks[t]
        radiance[t] = m * soft_masks[t]
    return radiance, opacity


def dense_smoke(frames: np.ndarray, soft_masks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Dense smoke: radiance ``f_g(M) * grey(I)`` and opacity ``f_g(M)``, each (T,H,W) in [0,1]."""
    radiance = np.clip(soft_masks * to_gray(frames), 0.0, 1.0)
    return radiance.astype(np.float32), np.clip(soft_masks, 0.0, 1.0).astype(np.float32)
