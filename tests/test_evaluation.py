"""Scores of renders: per-frame PSNR/SSIM means, the black baseline, composites, side-by-side movies."""

import numpy as np
import pytest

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
    placed = side_by_side(radiance, background)
    assert len(placed) == 2 and placed[1].shape == (4, 8, 3) and placed[-1].shape == (4, 8, 3)
    np.testing.assert_array_equal(placed[0][:, :4], np.repeat(radiance[0][..., None], 3, axis=-1))
    np.testing.assert_array_equal(placed[0][:, 4:], background[0])
    with pytest.raises(IndexError):
        placed[2]


def test_a_movie_written_from_frames_made_one_at_a_time_equals_the_one_from_the_stack(tmp_path):
    from wildsmoke.io.video import write_mp4

    rng = np.random.default_rng(0)
    stack = rng.random((5, 16, 24)).astype(np.float32)
    write_mp4(tmp_path / "stack.mp4", stack, 10.0)
    write_mp4(tmp_path / "lazy.mp4", side_by_side(stack[:, :, :12], stack[:, :, 12:]), 10.0)
    assert (tmp_path / "stack.mp4").read_bytes() == (tmp_path / "lazy.mp4").read_bytes()


def test_evaluate_predictions_scores_against_a_smaller_truth_or_against_the_extracted_smoke():
    rng = np.random.default_rng(3)
    render = rng.random((6, 16, 16)).astype(np.float32) * 0.5
    outputs = {"input_view": render, "input_alpha": render, "novel_view": render[::-1].copy(), "novel_alpha": render}
    truth = {"smoke_input": np.full((6, 8, 8), 0.25, np.float32), "smoke_novel": np.full((6, 8, 8), 0.25, np.float32)}
    metrics, movies = evaluate_predictions(outputs, render, 4, truth)
    assert {"reconstruction", "novel_view", "future_input_view", "future_novel_view"} <= set(metrics)
    assert metrics["reconstruction_vs_extracted"]["psnr"] >= 99.0  # the render is the smoke it was fitted to
    assert len(movies["input"]) == 6 and movies["input"][0].shape[:2] == (16, 32)  # the truth at the working size, beside
    background = np.full((6, 16, 16, 3), 0.5, np.float32)
    video = composite(render, render, background)
    metrics, movies = evaluate_predictions(outputs, render, 4, None, background, video)
    assert "future_input_vs_extracted" in metrics and metrics["composite"]["psnr"] >= 99.0
    assert len(movies["novel"]) == 6 and movies["novel"][0].shape[:2] == (16, 16)
