import math

import numpy as np
import pytest

from wildsmoke.metrics import SSIM_C1, extraction_metrics, iou, mean_iou, psnr, ssim


def test_psnr_known_answers():
    assert psnr(np.full(4, 0.1), np.zeros(4)) == np.float64(20.0)
    assert psnr(np.zeros(4), np.zeros(4)) == 100.0  # capped by MSE_FLOOR
    region = np.array([True, False, False, False])
    assert psnr(np.array([0.1, 1, 1, 1]), np.zeros(4), region) == np.float64(20.0)
    assert math.isnan(psnr(np.ones(4), np.zeros(4), np.zeros(4, bool)))


def test_iou_edge_cases():
    a = np.zeros((4, 4), bool)
    assert iou(a, a) == 1.0
    b = a.copy()
    b[:2] = True
    assert iou(a, b) == 0.0
    assert iou(b, b) == 1.0
    assert mean_iou(np.stack([a, b]), np.stack([a, a])) == 0.5


def test_extraction_metrics_report_baselines_beside_each_figure():
    rng = np.random.default_rng(0)
    alpha = rng.uniform(0, 1, (2, 8, 8)).astype(np.float32)
    frames = rng.uniform(0, 1, (2, 8, 8, 3)).astype(np.float32)
    metrics = extraction_metrics(frames, alpha, alpha * 0.8, alpha, frames, alpha, alpha * 0.8, frames, 0.03)
    assert metrics["opacity_psnr"] == 100.0 and metrics["smoke_psnr"] == 100.0
    assert metrics["mask_iou"] == mean_iou(alpha > 0.5, alpha > 0.03)
    assert metrics["opacity_psnr_all_zero"] < 20 and "background_psnr_in_smoke_frame_itself" in metrics
    dense = extraction_metrics(frames, alpha, alpha, alpha, None, alpha, alpha, frames, 0.03)
    assert "background_psnr_in_smoke" not in dense


def test_ssim_known_answers():
    rng = np.random.default_rng(0)
    image = rng.random((32, 32))
    assert ssim(image, image) == pytest.approx(1.0)
    c1 = SSIM_C1
    assert ssim(np.full((16, 16), 0.2), np.full((16, 16), 0.4)) == pytest.approx((2 * 0.08 + c1) / (0.04 + 0.16 + c1))
    noisy = [ssim(image, np.clip(image + s * rng.standard_normal(image.shape), 0, 1)) for s in (0.01, 0.05, 0.2)]
    assert noisy[0] > noisy[1] > noisy[2]
