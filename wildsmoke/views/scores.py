"""Generated views against ground-truth renders: PSNR / SSIM per offset, and a contact sheet."""

from __future__ import annotations

import numpy as np

from wildsmoke.core.metrics import psnr, ssim
from wildsmoke.core.preview import pick_frames


# ---------------------------------------------------------------------------------------------
# Scores and preview
# ---------------------------------------------------------------------------------------------
def view_scores(
    images: np.ndarray, alpha: np.ndarray, true_images: np.ndarray, true_alpha: np.ndarray, offsets: tuple[float, ...]
) -> dict[str, dict[str, float]]:
    """PSNR (dB, peak 1) and SSIM per offset of views (T,V,H,W) against the truth (T,V,H,W).

    Returns {f"{offset:g}": {"smoke_psnr", "smoke_ssim", "alpha_psnr", "alpha_ssim", "smoke_change_psnr",
    "smoke_psnr_frames"}}: ``smoke_change_psnr`` scores the frame-to-frame change of the views (T-1 changes)
    against the truth's, so views that flicker (or lag) score low where each frame alone may score well
    (NaN for one frame); ``smoke_psnr_frames`` (T,) each frame's own PSNR.
    """
    out = {}
    for i, offset in enumerate(offsets):
        change = np.diff(np.asarray(images[:, i], np.float64), axis=0)
        true_change = np.diff(np.asarray(true_images[:, i], np.float64), axis=0)
        out[f"{offset:g}"] = {
            "smoke_psnr": psnr(images[:, i], true_images[:, i]),
            "smoke_ssim": ssim(images[:, i], true_images[:, i]),
            "alpha_psnr": psnr(alpha[:, i], true_alpha[:, i]),
            "alpha_ssim": ssim(alpha[:, i], true_alpha[:, i]),
            "smoke_change_psnr": psnr(change, true_change) if len(change) else float("nan"),
            "smoke_psnr_frames": [psnr(image, truth) for image, truth in zip(images[:, i], true_images[:, i])],
        }
    return out


def contact_sheet(images: np.ndarray, smoke: np.ndarray, frames: int = 6) -> np.ndarray:
    """Preview (h, w) float32 in [0,1]: rows = up to ``frames`` frames spread over T, columns =
    the input smoke (T,H,W) then each view of images (T,V,H,W)."""
    index = pick_frames(len(smoke), frames)
    rows = [np.concatenate([smoke[t], *images[t]], axis=1) for t in index]
    return np.clip(np.nan_to_num(np.concatenate(rows, axis=0).astype(np.float32)), 0.0, 1.0)
