import math

import numpy as np
import pytest

from wildsmoke.core.metrics import SSIM_C1, extraction_metrics, iou, mean_iou, psnr, ssim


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


def test_mask_baseline_copies_the_annotated_frame():
    late = np.zeros((3, 8, 8), np.float32)
    late[1:, 2:6, 2:6] = 0.5  # smoke from frame 1 on, annotated there
    frames = np.zeros((3, 8, 8, 3), np.float32)
    first = extraction_metrics(frames, late, late, late, None, late, late, frames, 0.03)
    annotated = extraction_metrics(frames, late, late, late, None, late, late, frames, 0.03, reference_frame=1)
    assert first["mask_iou_copy_reference"] == 1.0 / 3.0  # frame 0's empty mask matches only frame 0
    assert annotated["mask_iou_copy_reference"] == 2.0 / 3.0


def test_ssim_known_answers():
    rng = np.random.default_rng(0)
    image = rng.random((32, 32))
    assert ssim(image, image) == pytest.approx(1.0)
    c1 = SSIM_C1
    assert ssim(np.full((16, 16), 0.2), np.full((16, 16), 0.4)) == pytest.approx((2 * 0.08 + c1) / (0.04 + 0.16 + c1))
    noisy = [ssim(image, np.clip(image + s * rng.standard_normal(image.shape), 0, 1)) for s in (0.01, 0.05, 0.2)]
    assert noisy[0] > noisy[1] > noisy[2]


def test_false_smoke_over_bright_background_counts_only_bright_smoke_free_pixels():
    from wildsmoke.core.metrics import false_smoke_over_bright

    background = np.zeros((2, 20, 20, 3), np.float32)
    background[:, :, 10:] = 0.95  # the right half is bright
    truth = np.zeros((2, 20, 20), np.float32)
    truth[:, :5] = 0.8  # true smoke in the top rows
    alpha = np.zeros_like(truth)
    alpha[0, 10:14, 12:15] = 0.9  # false smoke over bright: a 4x3 blob
    alpha[1, 10:14, 2:5] = 0.9  # false smoke over dark: not counted
    alpha[:, :5, 12:] = 0.9  # true smoke over bright: not counted
    found = false_smoke_over_bright(alpha, truth, background)
    bright_free = 2 * 15 * 10
    assert found["false_smoke_bright_blob_px"] == 12
    assert abs(found["false_smoke_bright_frac"] - 12 / bright_free) < 1e-9
    assert abs(found["bright_background_frac"] - bright_free / truth.size) < 1e-9
    none = false_smoke_over_bright(alpha, truth, background * 0.5)
    assert none["false_smoke_bright_frac"] == 0.0 and none["false_smoke_bright_blob_px"] == 0.0


def test_extraction_metrics_list_the_per_frame_iou_behind_the_mean():
    rng = np.random.default_rng(0)
    alpha = rng.random((5, 8, 8)).astype(np.float32)
    frames = np.repeat(alpha[..., None], 3, axis=-1)
    metrics = extraction_metrics(frames, alpha, alpha, alpha, None, alpha * 0.9, alpha, frames, 0.3)
    assert len(metrics["mask_iou_per_frame"]) == 5
    assert abs(np.mean(metrics["mask_iou_per_frame"]) - metrics["mask_iou"]) < 1e-12
