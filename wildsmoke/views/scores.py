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

    Returns {f"{offset:g}": {"smoke_psnr", "smoke_ssim", "alpha_psnr", "alpha_ssim"}}.
    """
    out = {}
    for i, offset in enumerate(offsets):
        out[f"{offset:g}"] = {
            "smoke_psnr": psnr(images[:, i], true_images[:, i]),
            "smoke_ssim": ssim(images[:, i], true_images[:, i]),
            "alpha_psnr": psnr(alpha[:, i], true_alpha[:, i]),
            "alpha_ssim": ssim(alpha[:, i], true_alpha[:, i]),
        }
    return out


def contact_sheet(images: np.ndarray, smoke: np.ndarray, frames: int = 6) -> np.ndarray:
    """Preview (h, w) float32 in [0,1]: rows = up to ``frames`` frames spread over T, columns =
    the input smoke (T,H,W) then each view of images (T,V,H,W)."""
    index = pick_frames(len(smoke), frames)
    rows = [np.concatenate([smoke[t], *images[t]], axis=1) for t in index]
    return np.clip(np.nan_to_num(np.concatenate(rows, axis=0).astype(np.float32)), 0.0, 1.0)
