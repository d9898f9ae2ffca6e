import numpy as np
import pytest

from wildsmoke.clean.annotate import fit_reference_mask, grabcut_mask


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


def test_reference_mask_marking_the_whole_frame_is_refused():
    with pytest.raises(
        ValueError,
        match=r"ref\.png: the reference mask marks the whole frame \(every pixel nonzero\) as "
        r"smoke; expected smoke against background, at most 99% of the frame",
    ):
        fit_reference_mask(np.ones((64, 96), bool), (64, 96), (32, 48), "ref.png")
    nearly = np.ones((32, 48), bool)
    nearly[0, :5] = False  # 99.7%: a white image with a few dark pixels, or an inverted mask
    with pytest.raises(ValueError, match=r"ref\.png: the reference mask marks 99\.7% of the frame as smoke; .*inverted"):
        fit_reference_mask(nearly, (64, 96), (32, 48), "ref.png")


def test_large_reference_masks_and_full_imported_masks_are_accepted():
    from wildsmoke.clean.annotate import MAX_REFERENCE_FRACTION

    large = np.ones((32, 48), bool)
    large[:, :1] = False  # 97.9%: dense smoke filling most of the view
    assert large.mean() < MAX_REFERENCE_FRACTION
    assert fit_reference_mask(large, (64, 96), (32, 48), "ref.png").sum() == large.sum()
    full = fit_reference_mask(np.ones((64, 96), bool), (64, 96), (32, 48), "masks (mask 7)", max_fraction=None)
    assert full.all()


def test_box_outside_a_downscaled_video_is_reported_in_source_pixels():
    from wildsmoke.clean.annotate import working_box

    # a 1920x1080 video worked at 480x270: the user's box and the source size, never working numbers
    with pytest.raises(
        ValueError,
        match=r"config: scenes\.s\.box = \[2000, 100, 2100, 300\]: lies outside the "
        r"video's 1920x1080 frame \(source pixels, WxH\); expected 0 <= x0 < x1 <= 1920 "
        r"and 0 <= y0 < y1 <= 1080",
    ):
        working_box([2000, 100, 2100, 300], (1080, 1920), (270, 480), "config: scenes.s.box")
    with pytest.raises(
        ValueError,
        match=r"config: scenes\.s\.box = \[100, 100, 105, 300\]: only 1x50 px at the working "
        r"size 480x270 \(the video's 1920x1080 frame .* scaled by 0\.25\); expected a box "
        r"at least 8 source pixels a side",
    ):
        working_box([100, 100, 105, 300], (1080, 1920), (270, 480), "config: scenes.s.box")
    with pytest.raises(ValueError, match=r"box = \[0, 0, 1920, 1080\]: covers all of the video's 1920x1080 frame"):
        working_box([0, 0, 1920, 1080], (1080, 1920), (270, 480), "config: scenes.s.box")


def test_box_is_scaled_to_the_working_size_and_cut_to_the_frame():
    from wildsmoke.clean.annotate import working_box

    assert working_box([560, 1640, 770, 1919], (1920, 1080), (192, 108), "b") == ((56, 164, 77, 192), None)
    box, note = working_box([1800, 100, 2000, 300.5], (1080, 1920), (270, 480), "config: scenes.s.box")
    assert box == (450, 25, 480, 75)
    assert note == (
        "config: scenes.s.box = [1800, 100, 2000, 300.5] reaches outside the video's 1920x1080 frame "
        "(source pixels, WxH): cut to [1800, 100, 1920, 300.5]"
    )


def test_grabcut_box_covering_the_whole_frame_is_refused():
    with pytest.raises(ValueError, match=r"box: box \[0, 0, 64, 48\] covers the whole 64x48 frame; expected background"):
        grabcut_mask(np.zeros((48, 64, 3), np.float32), (0, 0, 64, 48), 5, "box")


class Named(dict):
    """Snakemake's named lists, as far as the stage scripts use them (attributes, keys, items, [0])."""

    def __getattr__(self, name):
        try:
            return self[name]
        except KeyError:
            raise AttributeError(name) from None

    def __getitem__(self, key):
        return list(self.values())[key] if isinstance(key, int) else dict.__getitem__(self, key)


def run_stage_script(monkeypatch, name, **fields):
    """Run scripts/{name}.py with a stand-in ``snakemake`` object; runlog's start is stubbed (it would
    redirect this process's stderr and set its threads)."""
    import logging
    import runpy

    from tests.conftest import REPO
    from wildsmoke.io import runlog

    monkeypatch.setattr(runlog, "start", lambda path, stage, outputs, threads: logging.getLogger(f"wildsmoke.{stage}"))
    snakemake = Named(threads=1, **{k: Named(v) for k, v in fields.items()})
    return runpy.run_path(str(REPO / "scripts" / f"{name}.py"), init_globals={"snakemake": snakemake})


def test_annotate_script_reports_a_box_outside_a_downscaled_video_in_the_users_numbers(tmp_path, monkeypatch):
    from wildsmoke.io.h5 import write_h5

    frames = tmp_path / "frames.h5"
    write_h5(
        frames,
        {"frames": np.zeros((2, 27, 48, 3), np.float32)},
        {"stage": "test"},
        attrs={"source_height": 1080, "source_width": 1920},
    )
    with pytest.raises(
        ValueError,
        match=r"config: scenes\.city\.box = \[1950, 0, 2100, 500\]: lies outside the "
        r"video's 1920x1080 frame",
    ):
        run_stage_script(
            monkeypatch,
            "annotate",
            input={"frames": str(frames)},
            output={"mask": str(tmp_path / "m.png"), "preview": str(tmp_path / "p.png")},
            params={"box": [1950, 0, 2100, 500], "settings": {"grabcut_iterations": 1}, "reference_frame": 0},
            wildcards={"scene": "city"},
            log={"log": str(tmp_path / "annotate.log")},
        )
    assert not (tmp_path / "m.png").exists()


def _annotate(tmp_path, monkeypatch, frames, box, reference_frame):
    from wildsmoke.io.h5 import write_h5

    path = tmp_path / "frames.h5"
    write_h5(
        path, {"frames": frames}, {"stage": "test"}, attrs={"source_height": frames.shape[1], "source_width": frames.shape[2]}
    )
    run_stage_script(
        monkeypatch,
        "annotate",
        input={"frames": str(path)},
        output={"mask": str(tmp_path / "m.png"), "preview": str(tmp_path / "p.png")},
        params={"box": box, "settings": {"grabcut_iterations": 3}, "reference_frame": reference_frame},
        wildcards={"scene": "late"},
        log={"log": str(tmp_path / "annotate.log")},
    )
    from wildsmoke.io.png import read_mask_png

    return read_mask_png(tmp_path / "m.png")


def test_annotate_segments_the_reference_frame_it_is_given(tmp_path, monkeypatch):
    rng = np.random.default_rng(0)
    frames = np.repeat(rng.uniform(0.0, 0.3, (1, 48, 64, 3)).astype(np.float32), 3, axis=0)
    frames[2, 16:32, 24:40] = 0.9  # the smoke shows only in frame 2
    mask = _annotate(tmp_path, monkeypatch, frames, [16, 8, 48, 40], 2)
    assert mask[18:30, 26:38].all() and not mask[:, :20].any()
    with pytest.raises(ValueError, match=r"GrabCut found no smoke inside it \(the reference frame"):
        _annotate(tmp_path, monkeypatch, frames * 0.0, [16, 8, 48, 40], 2)  # a black frame: nothing to segment
    with pytest.raises(
        ValueError,
        match=r"config: scenes\.late\.reference_frame = 3: .*frames\.h5 holds frames 0\.\.2; expected 0 <= reference_frame <= 2",
    ):
        _annotate(tmp_path, monkeypatch, frames, [16, 8, 48, 40], 3)
