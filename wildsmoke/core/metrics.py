"""Image metrics against ground truth. Pure numpy, no I/O.

All images are float arrays in [0, 1]; shapes are broadcast-compatible.
"""

from dataclasses import dataclass

import cv2
import numpy as np

from wildsmoke.core.imaging import SMOKE_MASK_LEVEL, to_gray
from wildsmoke.settings import check_settings, setting

# PSNR of identical images is infinite; report it capped at this mean squared error floor
# (1e-10 -> 100 dB), so that JSON and tables stay finite.
MSE_FLOOR = 1e-10
# IoU of two empty masks is 1 by convention; this floor guards the union.
UNION_FLOOR = 1
# SSIM constants for peak 1 (Wang et al. 2004): K1 = 0.01, K2 = 0.03, Gaussian window 11, sigma 1.5.
SSIM_C1 = 0.01**2
SSIM_C2 = 0.03**2
SSIM_WINDOW = 11
SSIM_SIGMA = 1.5
# False smoke over a bright background: extracted opacity above FALSE_SMOKE_ALPHA where the
# true opacity is below FALSE_SMOKE_TRUE_ALPHA (clearly no smoke) and the clean background's
# luminance exceeds BRIGHT_LUMINANCE (white walls, sky: where a haze model confuses the
# background with smoke).
FALSE_SMOKE_ALPHA = 0.5
FALSE_SMOKE_TRUE_ALPHA = 0.1
BRIGHT_LUMINANCE = 0.8


def psnr(prediction: np.ndarray, target: np.ndarray, where: np.ndarray | None = None) -> float:
    """Peak signal-to-noise ratio in dB for peak value 1, optionally over a boolean region.

    An empty region has no error to measure and returns NaN.
    """
    diff = np.asarray(prediction, np.float64) - np.asarray(target, np.float64)
    sq = diff**2
    if where is not None:
        region = np.broadcast_to(where, sq.shape[: np.ndim(where)])
        if not region.any():
            return float("nan")
        sq = sq[region]
    return psnr_of_mse(float(sq.mean()))


def psnr_of_mse(mse: float) -> float:
    """PSNR in dB (peak 1) of a mean squared error, floored at MSE_FLOOR (100 dB)."""
    return float(10.0 * np.log10(1.0 / max(mse, MSE_FLOOR)))


def ssim(a: np.ndarray, b: np.ndarray) -> float:
    """Mean SSIM of images (..., H, W) in [0,1] (peak 1): Gaussian window 11, sigma 1.5, valid region."""
    a = np.asarray(a, np.float64).reshape(-1, *np.shape(a)[-2:])
    b = np.asarray(b, np.float64).reshape(a.shape)
    g = cv2.getGaussianKernel(SSIM_WINDOW, SSIM_SIGMA)
    half = SSIM_WINDOW // 2
    if min(a.shape[-2:]) < SSIM_WINDOW:
        raise ValueError(f"ssim: images {a.shape[-2:]}: expected at least {SSIM_WINDOW} px each side")

    def blur(x: np.ndarray) -> np.ndarray:
        return cv2.sepFilter2D(x, cv2.CV_64F, g, g)[half:-half, half:-half]

    scores = []
    for x, y in zip(a, b):
        mx, my = blur(x), blur(y)
        vx, vy, cxy = blur(x * x) - mx**2, blur(y * y) - my**2, blur(x * y) - mx * my
        num = (2 * mx * my + SSIM_C1) * (2 * cxy + SSIM_C2)
        den = (mx**2 + my**2 + SSIM_C1) * (vx + vy + SSIM_C2)
        scores.append(np.mean(num / den))  # den >= SSIM_C1 * SSIM_C2 > 0
    return float(np.mean(scores))


def iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two boolean masks of one shape; two empty masks score 1."""
    a = np.asarray(a, bool)
    b = np.asarray(b, bool)
    union = int(np.logical_or(a, b).sum())
    if union == 0:
        return 1.0
    return float(np.logical_and(a, b).sum() / max(union, UNION_FLOOR))


def frame_ious(a: np.ndarray, b: np.ndarray) -> list[float]:
    """IoU of each frame of boolean mask stacks (T, H, W)."""
    return [iou(x, y) for x, y in zip(a, b)]


def mean_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Mean over frames of the IoU of boolean mask stacks (T, H, W)."""
    return float(np.mean(frame_ious(a, b)))


def false_smoke_over_bright(alpha: np.ndarray, gt_alpha: np.ndarray, gt_background: np.ndarray) -> dict[str, float]:
    """Smoke extracted where there is none, over bright background.

    alpha, gt_alpha (T,H,W) opacities; gt_background (T,H,W,3) the clean plate, in [0, 1].
    Returns ``false_smoke_bright_frac``: of the pixels with a bright background
    (luminance > BRIGHT_LUMINANCE) and no true smoke (opacity < FALSE_SMOKE_TRUE_ALPHA), the
    fraction whose extracted opacity exceeds FALSE_SMOKE_ALPHA (0 when there are none);
    ``false_smoke_bright_blob_px``: the largest 8-connected blob of such pixels in any frame;
    ``bright_background_frac``: the fraction of all pixels with a bright, smoke-free background.
    """
    candidates = (to_gray(gt_background) > BRIGHT_LUMINANCE) & (gt_alpha < FALSE_SMOKE_TRUE_ALPHA)
    false = candidates & (alpha > FALSE_SMOKE_ALPHA)
    count = int(candidates.sum())
    largest = 0
    for frame in false:
        if frame.any():
            _, _, stats, _ = cv2.connectedComponentsWithStats(frame.astype(np.uint8), connectivity=8)
            largest = max(largest, int(stats[1:, cv2.CC_STAT_AREA].max()))
    return {
        "false_smoke_bright_frac": float(false.sum() / count) if count else 0.0,
        "false_smoke_bright_blob_px": float(largest),
        "bright_background_frac": float(count / max(candidates.size, UNION_FLOOR)),
    }


def extraction_metrics(
    frames: np.ndarray,
    masks: np.ndarray,
    smoke: np.ndarray,
    alpha: np.ndarray,
    background: np.ndarray | None,
    gt_alpha: np.ndarray,
    gt_smoke: np.ndarray,
    gt_background: np.ndarray,
    gt_threshold: float,
    reference_frame: int = 0,
) -> dict:
    """Extraction against ground truth, each figure beside a trivial baseline for scale
    (``mask_iou_per_frame`` is the list the mean ``mask_iou`` is taken over; the masks'
    baseline copies the true mask of ``reference_frame``, the annotated one, to every frame).

    frames, background, gt_background (T,H,W,3); masks (soft f_g(M)), smoke, alpha, gt_* (T,H,W);
    all in [0,1]. ``background`` is None for dense smoke (no dehazing).
    """
    truth = gt_alpha > gt_threshold
    zeros = np.zeros_like(alpha)
    per_frame = frame_ious(masks > SMOKE_MASK_LEVEL, truth)
    result = {
        "mask_iou": float(np.mean(per_frame)),
        "mask_iou_per_frame": per_frame,
        "mask_iou_copy_reference": mean_iou(np.broadcast_to(truth[reference_frame : reference_frame + 1], truth.shape), truth),
        "opacity_psnr": psnr(alpha, gt_alpha),
        "opacity_psnr_all_zero": psnr(zeros, gt_alpha),
        "smoke_psnr": psnr(smoke, gt_smoke),
        "smoke_psnr_all_black": psnr(zeros, gt_smoke),
        **false_smoke_over_bright(alpha, gt_alpha, gt_background),
    }
    if background is not None:
        result["background_psnr_in_smoke"] = psnr(background, gt_background, truth)
        result["background_psnr_in_smoke_frame_itself"] = psnr(frames, gt_background, truth)
    return result


@dataclass(frozen=True)
class EvaluateConfig:
    """The evaluation rules' settings (``evaluate:`` in the config)."""

    gt_alpha_threshold: float = setting(
        0.03, "ground-truth opacity above which a pixel counts as smoke", minimum=0.0, maximum=1.0
    )
    view_frame_stride: int = setting(2, "score the novel views of every n-th frame (rendering the ground truth costs)", minimum=1)

    def __post_init__(self):
        check_settings(self)
