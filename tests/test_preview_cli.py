import json

import numpy as np
import pytest
import torch

from wildsmoke.cli import main
from wildsmoke.core.preview import curve, overlay, strip
from wildsmoke.io.h5 import write_h5
from wildsmoke.io.png import write_png


def test_previews_are_finite_images_in_range():
    frames = np.random.default_rng(0).uniform(0, 1, (9, 8, 10, 3)).astype(np.float32)
    grey = np.full((9, 8, 10), np.nan, np.float32)
    image = strip([frames, grey])
    assert image.shape == (16, 60, 3) and np.isfinite(image).all()
    assert overlay(frames, np.ones((9, 8, 10))).max() <= 1.0
    for values in ([1.0, 0.5, 0.0], [3.0], [0.0, 0.0]):
        picture = curve(values)
        assert picture.shape == (240, 480, 3) and np.isfinite(picture).all()


def test_curve_spans_the_values_and_refuses_negative_ones():
    falling = curve(np.geomspace(0.3, 0.01, 200).tolist())
    rows = np.flatnonzero((falling[..., 2] > falling[..., 0] + 0.2).any(axis=1))  # the blue line
    assert rows.max() - rows.min() > 150  # from near the top to near the bottom of 240 rows
    with pytest.raises(ValueError, match="values must be >= 0"):
        curve(np.log10([0.3, 0.1]).tolist())  # logs already: the mistake that drew a flat line


def test_inspect_prints_provenance_of_every_kind_of_output(tmp_path, capsys):
    provenance = {
        "stage": "demo",
        "params": {"k": 1},
        "wildsmoke_version": "0.1.0",
        "inputs": {"video": {"path": "v.mp4", "sha256": "ab" * 32}},
    }
    write_h5(tmp_path / "a.h5", {"x": np.ones((2, 3), np.float32)}, provenance, attrs={"fps": 24.0})
    write_png(tmp_path / "a.png", np.zeros((4, 4), np.uint8), provenance)
    (tmp_path / "a.json").write_text(json.dumps({"metrics": {"psnr": 30.0}, "provenance": provenance}))
    torch.save({"state_dict": {"w": torch.zeros(3)}, "provenance": provenance}, tmp_path / "a.pt")
    for name in ["a.h5", "a.png", "a.json", "a.pt"]:
        assert main(["inspect", str(tmp_path / name)]) == 0
        shown = capsys.readouterr().out
        assert "stage: demo" in shown and "input video: v.mp4 sha256 abababababababab" in shown, name
    assert main(["inspect", str(tmp_path / "missing.h5")]) == 1
    assert "no such file" in capsys.readouterr().err
