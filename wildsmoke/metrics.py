"""Image metrics against ground truth. Pure numpy, no I/O.

All images are float arrays in [0, 1]; shapes are broadcast-compatible.
"""

import numpy as np

# PSNR of identical images is infinite; report it capped at this mean squared error floor
# (1e-10 -> 100 dB), so that JSON and tables stay finite.
MSE_FLOOR = 1e-10
# IoU of two empty masks is 1 by convention; this floor guards the union.
UNION_FLOOR = 1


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
    return float(10.0 * np.log10(1.0 / max(float(sq.mean()), MSE_FLOOR)))


def iou(a: np.ndarray, b: np.ndarray) -> float:
    """Intersection over union of two boolean masks of one shape; two empty masks score 1."""
    a = np.asarray(a, bool)
    b = np.asarray(b, bool)
    union = int(np.logical_or(a, b).sum())
    if union == 0:
        return 1.0
    return float(np.logical_and(a, b).sum() / max(union, UNION_FLOOR))


def mean_iou(a: np.ndarray, b: np.ndarray) -> float:
    """Mean over frames of the IoU of boolean mask stacks (T, H, W)."""
    return float(np.mean([iou(x, y) for x, y in zip(a, b)]))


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
) -> dict[str, float]:
    """Extraction against ground truth, each figure beside a trivial baseline for scale.

    frames, background, gt_background (T,H,W,3); masks (soft f_g(M)), smoke, alpha, gt_* (T,H,W);
    all in [0,1]. ``background`` is None for dense smoke (no dehazing).
    """
    truth = gt_alpha > gt_threshold
    zeros = np.zeros_like(alpha)
    result = {
        "mask_iou": mean_iou(masks > 0.5, truth),
        "mask_iou_copy_reference": mean_iou(np.broadcast_to(truth[:1], truth.shape), truth),
        "opacity_psnr": psnr(alpha, gt_alpha),
        "opacity_psnr_all_zero": psnr(zeros, gt_alpha),
        "smoke_psnr": psnr(smoke, gt_smoke),
        "smoke_psnr_all_black": psnr(zeros, gt_smoke),
    }
    if background is not None:
        result["background_psnr_in_smoke"] = psnr(background, gt_background, truth)
        result["background_psnr_in_smoke_frame_itself"] = psnr(frames, gt_background, truth)
    return result
