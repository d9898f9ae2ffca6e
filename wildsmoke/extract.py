"""Clean-smoke extraction (paper Sec. 3.1c). Pure numpy, no file I/O.

Light smoke follows the haze model ``I = I_clean (1 - S) + A S``; dense smoke hides the
background, so the masked frame is the smoke itself.
"""

import numpy as np

from wildsmoke.imaging import to_gray

# |I_clean - A|^2 (summed over RGB) at which the background's contrast against the smoke
# colour is too small to measure S: there S is weighted towards 0 by
# w = c / (c + CONTRAST_FLOOR). At a typical contrast of 0.1 the bias is 1e-3 / 0.1 = 1%.
CONTRAST_FLOOR = 1e-3


def light_smoke(
    frames: np.ndarray, background: np.ndarray, atmospheric_light: np.ndarray, soft_masks: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Invert the haze model for light smoke.

    frames, background: (T,H,W,3) RGB in [0,1]; atmospheric_light: (3,) RGB; soft_masks: (T,H,W)
    f_g(M) in [0,1]. The scalar ``1 - S`` is the least-squares solution over the three channels
    of ``I - A = (1 - S)(I_clean - A)``, i.e. the paper's ``S = 1 - (I - A)/(I_clean - A)`` for
    colour. Returns (smoke radiance ``A S`` (T,H,W), opacity ``S`` (T,H,W)), both in [0, 1],
    zero outside the masks.
    """
    a = np.asarray(atmospheric_light, np.float32).reshape(1, 1, 1, 3)
    contrast = background - a
    observed = frames - a
    contrast_sq = (contrast**2).sum(axis=-1)
    transmission = (observed * contrast).sum(axis=-1) / np.maximum(contrast_sq, CONTRAST_FLOOR)
    confidence = contrast_sq / (contrast_sq + CONTRAST_FLOOR)
    opacity = np.clip(1.0 - transmission, 0.0, 1.0) * confidence * soft_masks
    radiance = np.clip(float(to_gray(a.reshape(3))) * opacity, 0.0, 1.0)
    return radiance.astype(np.float32), opacity.astype(np.float32)


def dense_smoke(frames: np.ndarray, soft_masks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Dense smoke: radiance ``f_g(M) * grey(I)`` and opacity ``f_g(M)``, each (T,H,W) in [0,1]."""
    radiance = np.clip(soft_masks * to_gray(frames), 0.0, 1.0)
    return radiance.astype(np.float32), np.clip(soft_masks, 0.0, 1.0).astype(np.float32)
