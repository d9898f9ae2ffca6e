import numpy as np
import pytest

from wildsmoke.annotate import fit_reference_mask, grabcut_mask


def test_reference_mask_at_source_size_is_resized_to_the_working_size():
    mask = np.zeros((64, 96), bool)
    mask[16:48, 24:72] = True
    fitted = fit_reference_mask(mask, (64, 96), (32, 48), "ref.png")
    assert fitted.shape == (32, 48)
    assert fitted[8:24, 12:36].all() and not fitted[:6].any()


def test_reference_mask_of_the_wrong_size_or_empty_is_refused():
    with pytest.raises(ValueError, match=r"ref.png: mask is 10x20 \(WxH\), expected the video's 96x64 or the working size 48x32"):
        fit_reference_mask(np.ones((20, 10), bool), (64, 96), (32, 48), "ref.png")
    with pytest.raises(ValueError, match=r"ref.png: the reference mask marks no smoke"):
        fit_reference_mask(np.zeros((32, 48), bool), (64, 96), (32, 48), "ref.png")


def test_grabcut_finds_a_bright_blob_in_its_box():
    y, x = np.mgrid[:48, :64]
    rng = np.random.default_rng(1)
    frame = np.stack([0.2 + 0.1 * rng.random((48, 64))] * 3, axis=-1)
    blob = ((x - 32) ** 2 + (y - 24) ** 2) < 100
    frame[blob] = 0.9
    mask = grabcut_mask(frame.astype(np.float32), (14, 6, 50, 42), 5, "box")
    overlap = (mask & blob).sum() / (mask | blob).sum()
    assert overlap > 0.8


def test_grabcut_box_outside_the_frame_is_refused():
    with pytest.raises(ValueError, match=r"box \[100, 100, 120, 120\] leaves no area inside the 64x48 frame"):
        grabcut_mask(np.zeros((48, 64, 3), np.float32), (100, 100, 120, 120), 5, "box")
