"""The suite report (wildsmoke/suite/report.py): columns found in the stages' metrics, mean and worst by direction, quarters."""

import math

from wildsmoke.suite.report import figure, markdown, quarter_ious, table


def _scene(iou, rot, views):
    return {
        "extraction": {"mask_iou": iou, "opacity_psnr": 20.0, "mask_iou_per_frame": [iou] * 8},
        "cameras": {"rot_err_median_deg": rot},
        "views": {"views": {"-10": {"smoke_psnr": views}, "10": {"smoke_psnr": views + 2}}},
    }


def test_mean_and_worst_follow_each_columns_direction():
    report = table({"a": _scene(0.9, 1.0, 20.0), "b": _scene(0.5, 3.0, 30.0)}, ("extraction", "cameras", "views"))
    columns = report["columns"]
    iou, rot, views = (columns.index(n) for n in ("mask IoU", "rot err median deg", "views smoke PSNR"))
    assert math.isclose(report["mean"][iou], 0.7)
    assert report["worst"][iou] == (0.5, "b")  # higher is better: the lowest is worst
    assert report["worst"][rot] == (3.0, "b")  # lower is better: the highest is worst
    assert report["rows"]["a"][views] == 21.0  # the mean over the offsets
    missing = columns.index("bg PSNR in smoke")
    assert report["rows"]["a"][missing] is None and report["mean"][missing] is None
    text = markdown("t", report, {"a": {"seed": 1}, "b": {"seed": 2}}, {"a": [0.9] * 4}, {"commit": "abc"})
    assert "| **worst** |" in text and "0.500 (b)" in text and "commit: abc" in text and "Q4" in text


def test_figure_and_quarters():
    assert figure({"x": {"y": 2}}, ("x", "y")) == 2.0
    assert figure({"x": {}}, ("x", "y")) is None
    assert figure({"x": float("nan")}, ("x",)) is None
    assert quarter_ious([1.0] * 2 + [0.0] * 2 + [0.5] * 2 + [1.0, 0.0]) == [1.0, 0.0, 0.5, 0.5]
    assert quarter_ious([1.0] * 10) == [1.0] * 4  # near-equal parts: 3, 3, 2, 2 frames
