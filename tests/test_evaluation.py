"""Scores of renders: per-frame PSNR/SSIM means, the black baseline, composites, side-by-side movies."""

import numpy as np

from wildsmoke.asset.evaluation import composite, evaluate_predictions, gt_scores, score, side_by_side
from wildsmoke.core.metrics import psnr


def test_score_is_the_mean_of_per_frame_psnr_with_the_black_baseline():
    rng = np.random.default_rng(0)
    target = rng.uniform(0, 0.5, (3, 16, 16)).astype(np.float32)
    prediction = np.clip(target + rng.normal(0, [[[0.01]], [[0.05]], [[0.1]]], target.shape), 0, 1).astype(np.float32)
    result = score(prediction, target)
    assert abs(result["psnr"] - np.mean([psnr(p, t) for p, t in zip(prediction, target)])) < 1e-9
    assert result["black_psnr"] < result["psnr"] and result["frames"] == 3 and 0 < result["ssim"] <= 1
    assert score(prediction[:0], target[:0]) == {"frames": 0}


def test_gt_scores_split_training_and_future_frames():
    truth = np.random.default_rng(1).uniform(0, 1, (5, 16, 16)).astype(np.float32)
    predictions = {"input_view": truth.copy(), "novel_view": np.zeros_like(truth)}
    predictions["input_view"][3:] = 0.0
    result = gt_scores(predictions, truth, truth, train=3)
    assert result["reconstruction"]["psnr"] == 100.0 and result["reconstruction"]["frames"] == 3
    assert result["future_input_view"]["frames"] == 2 and result["future_input_view"]["psnr"] < 20
    assert abs(result["novel_view"]["psnr"] - result["novel_view"]["black_psnr"]) < 1e-9


def test_composite_is_over_and_side_by_side_stacks_widths():
    background = np.full((2, 4, 4, 3), 0.5, np.float32)
    radiance, alpha = np.full((2, 4, 4), 0.3, np.float32), np.full((2, 4, 4), 0.6, np.float32)
    assert np.allclose(composite(radiance, alpha, background), 0.3 + 0.4 * 0.5)
    assert side_by_side(radiance, background).shape == (2, 4, 8, 3)


def test_evaluate_predictions_scores_against_a_smaller_truth_or_against_the_extracted_smoke():
    rng = np.random.default_rng(3)
    render = rng.random((6, 16, 16)).astype(np.float32) * 0.5
    outputs = {"input_view": render, "input_alpha": render, "novel_view": render[::-1].copy(), "novel_alpha": render}
    truth = {"smoke_input": np.full((6, 8, 8), 0.25, np.float32), "smoke_novel": np.full((6, 8, 8), 0.25, np.float32)}
    metrics, movies = evaluate_predictions(outputs, render, 4, truth)
    assert {"reconstruction", "novel_view", "future_input_view", "future_novel_view"} <= set(metrics)
    assert metrics["reconstruction_vs_extracted"]["psnr"] >= 99.0  # the render is the smoke it was fitted to
    assert movies["input"].shape[:3] == (6, 16, 32)  # the truth brought to the working size, beside the render
    background = np.full((6, 16, 16, 3), 0.5, np.float32)
    video = composite(render, render, background)
    metrics, movies = evaluate_predictions(outputs, render, 4, None, background, video)
    assert "future_input_vs_extracted" in metrics and metrics["composite"]["psnr"] >= 99.0
    assert movies["novel"].shape[:3] == (6, 16, 16)
