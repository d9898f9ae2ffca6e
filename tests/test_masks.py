"""Tests of wildsmoke.masks: propagation, f_g boundary smoothing, smoke-type decision.

Default tests build small synthetic clips in memory: a textured background panning left
(a camera moving past it) with a soft bright blob of smoke drifting up through it.
The ``slow`` test reads the toy scene from the shared test data and checks the acceptance IoU.
"""

import dataclasses

import cv2
import numpy as np
import pytest
import torch

from tests.conftest import SHARED_DATA
from wildsmoke.clean.masks import complete as masks_complete
from wildsmoke.clean.masks.complete import (
    change_evidence,
    classify_smoke_type,
    complete_masks,
    masks_from_reference,
    smoke_visibility,
)
from wildsmoke.clean.masks.propagate import MaskConfig, propagate_masks, smooth_boundary
from wildsmoke.core.metrics import iou, mean_iou

# Fewer optimiser steps than the defaults: same method, ~10x faster, which keeps this file
# well inside its time budget. On the tracking clip below it scores within 0.02 of the defaults.
FAST = MaskConfig(initial_steps=60, update_steps=5, refine_steps=60, batch_size=512)

# Where the GT opacity of the synthetic blob counts as smoke (as alpha > 0.03 does for the
# synthetic scenes: a faint but visible edge).
SMOKE_ALPHA = 0.05


def synthetic_clip(n_frames=8, size=64, peak_opacity=0.6, opaque_gain=0.0, rise_px=1.5, pan_px=2.0, seed=0):
    """frames (T,S,S,3) float32 in [0,1] and opacity (T,S,S): a blurred-noise texture panning
    left by ``pan_px`` per frame, composited with a Gaussian blob of grey smoke (0.85) rising
    ``rise_px`` per frame. ``opaque_gain`` > 0 makes the blob opaque: min(1, gain * gaussian)."""
    rng = np.random.default_rng(seed)
    width = size + int(np.ceil(pan_px * n_frames)) + 2
    tex = cv2.GaussianBlur(rng.random((size, width, 3)).astype(np.float32), (0, 0), 1.2)
    tex = (tex - tex.min()) / (tex.max() - tex.min()) * 0.6 + 0.05
    yy, xx = np.mgrid[0:size, 0:size].astype(np.float32)
    radius = size / 8
    frames, alphas = [], []
    for t in range(n_frames):
        x0 = pan_px * t
        i, f = int(x0), x0 - int(x0)
        bg = (1 - f) * tex[:, i : i + size] + f * tex[:, i + 1 : i + 1 + size]
        g = np.exp(-((yy - (size * 0.6 - rise_px * t)) ** 2 + (xx - size * 0.5) ** 2) / (2 * radius**2))
        a = np.minimum(1.0, opaque_gain * g) if opaque_gain > 0 else peak_opacity * g
        frames.append(bg * (1 - a[..., None]) + a[..., None] * np.float32(0.85))
        alphas.append(a)
    return np.stack(frames).astype(np.float32), np.stack(alphas).astype(np.float32)


@pytest.fixture(scope="module")
def tracked():
    frames, alpha = synthetic_clip()
    truth = alpha > SMOKE_ALPHA
    calls = []
    out = propagate_masks(frames, truth[0], 0, FAST, progress=calls.append)
    return frames, truth, out, calls


def test_tracks_a_moving_blob(tracked):
    frames, truth, out, _ = tracked
    assert out.shape == truth.shape and out.dtype == bool
    copy = np.repeat(truth[:1], len(truth), axis=0)
    # Copying the reference scores 0.71 here (the blob rises 10 px, half its radius of
    # visible opacity); the tracker measured 0.90-0.93 over seeds. 0.85 still demands that it
    # follows the blob, and the last frame, where copying is worst, must beat copying.
    assert mean_iou(copy, truth) < 0.75
    assert mean_iou(out, truth) > 0.85
    assert iou(out[-1], truth[-1]) > iou(copy[-1], truth[-1]) + 0.2


def test_progress_adds_up_to_the_frame_count(tracked):
    frames, _, _, calls = tracked
    assert sum(calls) == len(frames)


def test_reference_frame_is_returned_unchanged():
    frames, alpha = synthetic_clip(n_frames=5)
    truth = alpha > SMOKE_ALPHA
    ref = truth[2].copy()
    ref[0, 0] = True  # a pixel no method would produce: the reference must come back as given
    out = propagate_masks(frames, ref, 2, FAST)
    assert np.array_equal(out[2], ref)
    assert out[0].any() and out[4].any()  # both directions were propagated
    assert iou(out[0], truth[0]) > 0.7 and iou(out[4], truth[4]) > 0.7


def test_a_worker_computing_the_next_frames_features_gives_the_same_masks():
    frames, alpha = synthetic_clip(n_frames=6)
    truth = alpha > SMOKE_ALPHA
    for reference in (0, 3):  # forwards only; both ways from the middle
        one = propagate_masks(frames, truth[reference], reference, FAST)
        two = propagate_masks(frames, truth[reference], reference, FAST, workers=2)
        assert np.array_equal(one, two) and two[-1].any()


def test_same_seed_same_masks_and_threads_restored():
    frames, alpha = synthetic_clip(n_frames=4)
    ref = alpha[0] > SMOKE_ALPHA
    threads = torch.get_num_threads()
    a = propagate_masks(frames, ref, 0, FAST)
    b = propagate_masks(frames, ref, 0, FAST)
    assert np.array_equal(a, b)
    assert torch.get_num_threads() == threads  # the caller's thread setting is restored


def _hard_cases():
    frames, alpha = synthetic_clip(n_frames=6, size=48)
    ref = alpha[0] > SMOKE_ALPHA
    dark_and_bright = frames.copy()
    dark_and_bright[2] = 0.0
    dark_and_bright[3] = 1.0
    leaving, leaving_alpha = synthetic_clip(n_frames=8, size=48, rise_px=7.0)  # gone by frame 7
    tiny = np.zeros_like(ref)
    tiny[20, 20] = True
    return {
        "black_and_saturated_frames": (dark_and_bright, ref),
        "all_black": (np.zeros_like(frames), ref),
        "all_saturated": (np.ones_like(frames), ref),
        "full_frame_mask": (frames, np.ones_like(ref)),
        "smoke_leaves_the_frame": (leaving, leaving_alpha[0] > SMOKE_ALPHA),
        "one_pixel_mask": (frames, tiny),
        "single_frame": (frames[:1], ref),
    }


@pytest.mark.parametrize("case", list(_hard_cases()))
def test_hard_cases_stay_finite_and_well_formed(case):
    frames, ref = _hard_cases()[case]
    out = propagate_masks(frames, ref, 0, FAST)
    assert out.shape == frames.shape[:3] and out.dtype == bool
    assert np.array_equal(out[0], ref)
    soft = smooth_boundary(out, FAST.smoothing_sigma)
    assert soft.dtype == np.float32 and np.isfinite(soft).all()
    assert soft.min() >= 0.0 and soft.max() <= 1.0
    v = smoke_visibility(frames, out)
    assert np.isfinite(v) and 0.0 <= v <= 1.0
    assert classify_smoke_type(frames, out, FAST) in ("light", "dense")


def test_smoke_leaving_the_frame_empties_the_mask():
    frames, alpha = synthetic_clip(n_frames=10, size=48, rise_px=6.0)
    truth = alpha > SMOKE_ALPHA
    assert not truth[-1].any()
    out = propagate_masks(frames, truth[0], 0, FAST)
    area = out.sum(axis=(1, 2))
    # It follows the blob out: the mask shrinks to a small fraction of its start.
    assert area[-1] < 0.2 * area[0]


def test_invalid_inputs_are_rejected():
    frames, alpha = synthetic_clip(n_frames=3, size=32)
    ref = alpha[0] > SMOKE_ALPHA
    with pytest.raises(ValueError, match="empty"):
        propagate_masks(frames, np.zeros_like(ref), 0, FAST)
    with pytest.raises(ValueError, match="does not match"):
        propagate_masks(frames, ref[:-1], 0, FAST)
    with pytest.raises(ValueError, match="reference_index"):
        propagate_masks(frames, ref, 3, FAST)


def test_smooth_boundary_range_and_sigma_zero():
    m = np.zeros((2, 40, 40), bool)
    m[0, 10:30, 10:30] = True
    m[1] = True
    zero = smooth_boundary(m, 0.0)
    assert zero.dtype == np.float32 and np.array_equal(zero, m.astype(np.float32))
    soft = smooth_boundary(m, 2.0)
    assert soft.dtype == np.float32 and soft.shape == m.shape
    assert soft.min() >= 0.0 and soft.max() <= 1.0
    # Interior stays ~1, far outside ~0, the edge is soft and the area is conserved.
    assert soft[0, 20, 20] > 0.99 and soft[0, 2, 2] < 1e-3
    assert 0.3 < soft[0, 10, 20] < 0.7
    assert abs(soft[0].sum() - m[0].sum()) < 1e-3 * m[0].sum()
    # A full-frame mask stays 1 (edges replicated, no darkening at the border).
    assert np.allclose(soft[1], 1.0)
    with pytest.raises(ValueError):
        smooth_boundary(m, -1.0)


def test_smoke_type_light_versus_dense():
    light, a_light = synthetic_clip(peak_opacity=0.3)
    dense, a_dense = synthetic_clip(opaque_gain=20.0)
    v_light = smoke_visibility(light, a_light > SMOKE_ALPHA)
    v_dense = smoke_visibility(dense, a_dense > SMOKE_ALPHA)
    # Opacity 0.3 at the peak leaves the core's transmittance at 0.7-0.9: measured 0.79.
    # The opaque blob hides the texture: measured ~0.
    assert v_light > 0.6 and v_dense < 0.1
    cfg = MaskConfig()
    assert classify_smoke_type(light, a_light > SMOKE_ALPHA, cfg) == "light"
    assert classify_smoke_type(dense, a_dense > SMOKE_ALPHA, cfg) == "dense"


def test_visibility_without_a_measurable_frame_is_one():
    frames, alpha = synthetic_clip(n_frames=2, size=32)
    assert smoke_visibility(frames, np.zeros(alpha.shape, bool)) == 1.0
    assert smoke_visibility(np.zeros_like(frames), alpha > SMOKE_ALPHA) == 1.0


def test_config_fields_are_plain_values_with_defaults_and_ranges():
    fields = dataclasses.fields(MaskConfig)
    for field in fields:
        assert field.type in ("int", "float", "str", "bool"), field.name
        assert field.default is not dataclasses.MISSING, field.name
    assert all("minimum" in f.metadata for f in fields)  # every field has its range
    MaskConfig()  # the defaults lie inside their ranges
    with pytest.raises(ValueError, match="state_decay"):
        MaskConfig(state_decay=1.5)
    with pytest.raises(dataclasses.FrozenInstanceError):
        MaskConfig().seed = 1


def _read_scene(name):
    cap = cv2.VideoCapture(str(SHARED_DATA / name / "video.mp4"))
    frames = []
    while True:
        ok, bgr = cap.read()
        if not ok:
            break
        frames.append(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB).astype(np.float32) / 255.0)
    cap.release()
    ref = cv2.imread(str(SHARED_DATA / name / "reference_mask.png"), cv2.IMREAD_GRAYSCALE) > 127
    alpha = np.load(SHARED_DATA / name / "gt.npz")["alpha_input"].astype(np.float32)
    return np.stack(frames), ref, alpha


def faint_rim_clip():
    """``tests.test_reveal.panning_scene`` with a faint smoke rim (opacity 0.15, 3 px) each side of
    its opaque band, the band alone as the masks, and the cameras that film it."""
    from tests.test_reveal import panning_cameras, panning_scene

    frames, _, background = panning_scene()
    rim = np.zeros(frames.shape[:3], bool)
    rim[:, :, 21:24] = rim[:, :, 36:39] = True
    frames[rim] = 0.85 * background[rim] + 0.15 * 0.9
    band = np.zeros(frames.shape[:3], bool)
    band[:, :, 24:36] = True
    return frames, band, rim, panning_cameras(frames)


def test_completion_adds_the_faint_rim_and_nothing_far_from_the_masks():
    frames, band, rim, cameras = faint_rim_clip()
    completed, summary = complete_masks(frames, band, 0, *cameras, MaskConfig())
    assert np.array_equal(completed[0], band[0])  # the annotated reference stays as drawn
    later = slice(1, None)
    assert completed[later][rim[later]].mean() > 0.85  # the rim's outer column is half-blurred away (complete_sigma_px)
    reach = np.zeros_like(rim)
    reach[:, :, 20:40] = True  # the band, the rim and the one column each side that the smoothing blurs it into
    assert not completed[~reach].any()
    assert summary.startswith("completion added ")
    off, line = complete_masks(frames, band, 0, *cameras, MaskConfig(complete_reach_px=0))
    assert np.array_equal(off, band) and line == "completion off"


def test_completion_without_a_background_or_a_depth_changes_nothing():
    frames, band, _, cameras = faint_rim_clip()
    flat = np.full_like(frames, 0.5)  # a flat frame: no colour to fit the smoke's grey against
    completed, summary = complete_masks(flat, band, 0, *cameras, MaskConfig())
    assert np.array_equal(completed, band) and "too uniform" in summary
    unmeasured = np.full_like(cameras.depth, np.nan)
    completed, _ = complete_masks(frames, band, 0, cameras.c2w, cameras.K, unmeasured, MaskConfig())
    assert np.array_equal(completed, band)  # no other frame is found: the background is the frame itself
    for edge_case in (np.zeros_like(band), np.ones_like(band)):  # empty masks: nothing near; full: nothing clean
        completed, _ = complete_masks(frames, edge_case, 0, *cameras, MaskConfig())
        assert np.array_equal(completed, edge_case)


def test_change_evidence_marks_the_rim_that_other_frames_show_smoke_free():
    frames, band, rim, cameras = faint_rim_clip()
    config = MaskConfig(change_gain=2.0)
    evidence, summary = change_evidence(frames, band, *cameras, config)
    assert evidence.shape == band.shape and evidence.dtype == np.float32 and np.isfinite(evidence).all()
    later = slice(1, None)
    # the rim changes the background by 0.15 |0.9 - B|: mostly well above two grey levels
    assert np.median(evidence[later][rim[later]]) > 1.0
    away = np.zeros_like(rim)
    away[:, :, :14] = away[:, :, 46:] = True  # more than CHANGE_NOISE_GAP_PX from the band and its rim
    assert np.median(evidence[away]) < 0.0  # the background seen elsewhere matches: evidence against smoke
    assert summary.startswith("change evidence on ")


def test_completion_and_change_evidence_hand_the_depth_reveal_their_workers(monkeypatch):
    from tests.test_reveal import record_workers

    frames, band, _, cameras = faint_rim_clip()
    given = record_workers(monkeypatch, masks_complete)
    complete_masks(frames, band, 0, *cameras, MaskConfig(), workers=2)
    change_evidence(frames, band, *cameras, MaskConfig(change_gain=2.0), workers=2)
    assert given == [2, 2]


def test_change_evidence_is_zero_without_a_background_and_finite_on_flat_frames():
    frames, band, _, cameras = faint_rim_clip()
    unmeasured = np.full_like(cameras.depth, np.nan)
    evidence, summary = change_evidence(frames, band, cameras.c2w, cameras.K, unmeasured, MaskConfig(change_gain=6.0))
    assert not evidence.any() and "off" in summary
    for flat in (np.zeros_like(frames), np.ones_like(frames)):  # black and saturated: every change is 0
        evidence, _ = change_evidence(flat, band, *cameras, MaskConfig(change_gain=20.0))
        assert np.isfinite(evidence).all() and (evidence <= 0.0).all()


def test_change_evidence_grows_the_mask_where_it_is_positive_and_is_checked():
    frames, alpha = synthetic_clip()
    truth = alpha > SMOKE_ALPHA
    plain = propagate_masks(frames, truth[0], 0, FAST)
    change = np.zeros(truth.shape, np.float32)
    grown = np.stack([cv2.dilate(m.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool) for m in plain])
    change[grown] = 8.0  # strong evidence of smoke over each mask grown by 2 px
    pushed = propagate_masks(frames, truth[0], 0, FAST, change=change)
    assert pushed[1:].sum() > plain[1:].sum()
    with pytest.raises(ValueError, match="change evidence"):
        propagate_masks(frames, truth[0], 0, FAST, change=change[:, :-1])
    change[2, 5, 5] = np.nan
    with pytest.raises(ValueError, match="change evidence is not finite"):
        propagate_masks(frames, truth[0], 0, FAST, change=change)


def _plane_cameras(frames, pan_px):
    """Cameras filming ``synthetic_clip``'s background as a plane: ``tests.test_reveal.panning_cameras``
    (the camera slides +x by ``pan_px`` px of it a frame) with the plane's depth at every pixel."""
    from tests.test_reveal import PLANE_DEPTH, panning_cameras

    cameras = panning_cameras(frames, speed=pan_px)
    return cameras._replace(depth=np.full_like(cameras.depth, PLANE_DEPTH))


def test_masks_from_reference_downscaled_from_a_later_frame_with_and_without_depth():
    frames, alpha = synthetic_clip(n_frames=8, size=96)
    truth = alpha > SMOKE_ALPHA
    config = dataclasses.replace(FAST, max_side_px=64, change_gain=6.0)  # 96 px frames: propagated on a 64 px grid
    cameras = _plane_cameras(frames, pan_px=2.0)
    out, lines = masks_from_reference(frames, truth[3], 3, config, (cameras.c2w, cameras.K, cameras.depth))
    assert out.shape == truth.shape and np.array_equal(out[3], truth[3])
    assert lines[0].startswith("completion") and lines[1].startswith("change evidence on") and len(lines) == 3
    assert mean_iou(out, truth) > 0.7
    unmeasured = cameras._replace(depth=np.full_like(cameras.depth, np.nan))
    off, lines = masks_from_reference(frames, truth[3], 3, config, (unmeasured.c2w, unmeasured.K, unmeasured.depth))
    assert "change evidence off" in lines[1] and len(lines) == 2  # nothing seen elsewhere: one propagation
    np.testing.assert_array_equal(off, propagate_masks(frames, truth[3], 3, config))
    plain, lines = masks_from_reference(frames, truth[3], 3, config)
    assert lines == [] and np.array_equal(plain, off)


@pytest.mark.slow
@pytest.mark.skipif(not (SHARED_DATA / "toy").is_dir(), reason="shared test data not found")
def test_toy_scene_acceptance():
    frames, ref, alpha = _read_scene("toy")
    cfg = MaskConfig()
    out = propagate_masks(frames, ref, 0, cfg)
    truth = alpha > 0.03
    # Copying the reference scores 0.58 and optical-flow warping 0.27 on this scene.
    assert mean_iou(out, truth) >= 0.80
    assert classify_smoke_type(frames, out, cfg) == "light"


def test_masks_script_completes_the_masks_with_the_geometry_stages_depth(tmp_path, monkeypatch):
    """scripts/masks.py reads geometry.h5 (cameras, depth), never dust3r.npz, and writes masks.h5."""
    from tests.test_annotate import run_stage_script
    from tests.test_io import dust3r_arrays
    from wildsmoke.io.h5 import read_attrs, read_h5, write_h5
    from wildsmoke.io.png import write_png

    frames, alpha = synthetic_clip(n_frames=4, size=32)
    write_h5(tmp_path / "frames.h5", {"frames": frames}, {"stage": "test"}, attrs={"source_height": 32, "source_width": 32})
    write_png(tmp_path / "reference_mask.png", (alpha[0] > SMOKE_ALPHA).astype(np.uint8) * 255)
    np.savez(tmp_path / "dust3r.npz", **dust3r_arrays(n=4, h=8, w=8))
    run_stage_script(
        monkeypatch,
        "geometry",
        input={"frames": str(tmp_path / "frames.h5"), "dust3r": str(tmp_path / "dust3r.npz")},
        output={"geometry": str(tmp_path / "geometry.h5")},
        params={"settings": {}},
        log={"log": str(tmp_path / "geometry.log")},
    )
    seen = []
    monkeypatch.setattr(masks_complete, "complete_masks", lambda *args: seen.append(args[3:6]) or (args[1], "completion stub"))
    run_stage_script(
        monkeypatch,
        "masks",
        input={
            "frames": str(tmp_path / "frames.h5"),
            "reference": str(tmp_path / "reference_mask.png"),
            "geometry": str(tmp_path / "geometry.h5"),
        },
        output={"masks": str(tmp_path / "masks.h5"), "preview": str(tmp_path / "masks.png")},
        params={"settings": {}, "smoke": "auto", "reference_frame": 0},
        log={"log": str(tmp_path / "masks.log")},
    )
    (masks,) = read_h5(tmp_path / "masks.h5", "masks")
    assert masks.shape == (4, 32, 32) and read_attrs(tmp_path / "masks.h5")["smoke_type"] in ("light", "dense")
    c2w, k, depth = read_h5(tmp_path / "geometry.h5", "c2w", "K", "depth")
    assert len(seen) == 1  # the completion got the geometry stage's cameras and depth, as stored
    for given, stored in zip(seen[0], (c2w, k, depth)):
        np.testing.assert_array_equal(given, stored)
