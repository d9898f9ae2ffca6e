"""Tests of wildsmoke.clean.reveal: push-pull filling, the background revealed by motion, the blend."""

import threading

import cv2
import numpy as np
import pytest

from wildsmoke.clean import reveal
from wildsmoke.clean.dehaze.fine_tuning import DehazeConfig, blend_revealed
from wildsmoke.clean.extract import ExtractConfig, extract_dense
from wildsmoke.clean.reveal import (
    DepthCameras,
    align_to_frames,
    combine_backgrounds,
    fill_unrevealed,
    push_pull,
    reveal_background,
    reveal_by_depth,
    reveal_hidden,
    smoke_free,
)
from wildsmoke.core.metrics import psnr


def panning_scene(t=12, h=48, w=64, speed=2, band=(24, 36), margin=4, seed=0):
    """A smooth random texture panning ``speed`` px a frame behind an opaque band fixed in the image.

    Returns frames ``(t,h,w,3)``, clean ``(t,h,w)`` bool (outside the band grown by ``margin``
    px, as ``reveal.smoke_free`` grows the masks) and the true background.
    """
    rng = np.random.default_rng(seed)
    wide = rng.uniform(0, 1, (h // 4 + 1, (w + speed * t) // 4 + 2, 3)).astype(np.float32)
    wide = cv2.resize(wide, (wide.shape[1] * 4, wide.shape[0] * 4), interpolation=cv2.INTER_CUBIC)[:h]
    background = np.stack([wide[:, speed * k : speed * k + w] for k in range(t)]).clip(0, 1)
    clean = np.ones((t, h, w), bool)
    clean[:, :, band[0] - margin : band[1] + margin] = False
    frames = background.copy()
    frames[:, :, band[0] : band[1]] = 0.9  # opaque smoke: the band shows nothing of the background
    return frames.astype(np.float32), clean, background.astype(np.float32)


def test_push_pull_keeps_known_pixels_and_fills_a_ramp_smoothly():
    h, w = 33, 40
    ramp = np.broadcast_to(np.linspace(0, 1, w, dtype=np.float32), (h, w))[..., None].copy()
    known = np.ones((h, w), bool)
    known[:, 12:28] = False
    filled = push_pull(np.where(known[..., None], ramp, 0.0), known)
    assert np.array_equal(filled[known], ramp[known])
    hole = filled[~known]
    assert np.isfinite(filled).all()
    assert ramp[known].min() <= hole.min() and hole.max() <= ramp[known].max()  # averages of known values
    assert np.abs(hole - ramp[~known]).max() < 0.25
    assert np.abs(np.diff(filled[..., 0], axis=1)).max() < 3 / (w - 1)  # no step: at most 3x the ramp's slope


def test_push_pull_with_nothing_known_is_zero():
    filled = push_pull(np.full((7, 9, 2), 3.0, np.float32), np.zeros((7, 9), bool))
    assert np.array_equal(filled, np.zeros((7, 9, 2), np.float32))


def test_fill_unrevealed_fills_only_the_unknown_pixels_of_each_frame():
    revealed = np.stack([np.full((8, 8, 3), 0.25, np.float32), np.full((8, 8, 3), 0.75, np.float32)])
    revealed[:, 3:5, 3:5] = 9.0  # unknown: smoke nobody saw behind
    known = np.ones((2, 8, 8), bool)
    known[:, 3:5, 3:5] = False
    known[1] = True  # nothing to fill in frame 1
    filled = fill_unrevealed(revealed, known)
    np.testing.assert_allclose(filled[0], 0.25, atol=1e-6)
    np.testing.assert_array_equal(filled[1], revealed[1])
    assert filled.dtype == np.float32


def test_reveal_recovers_a_background_panning_behind_an_opaque_band():
    frames, clean, truth = panning_scene()
    revealed, found = reveal_background(frames, clean, window=12)
    hidden = ~clean
    assert not found[clean].any()
    assert found[hidden].mean() > 0.9  # a 20 px strip, panning 2 px a frame, over 12 frames
    assert psnr(revealed[found], truth[found]) > 28.0
    assert psnr(frames[hidden], truth[hidden]) < 15.0  # the frame itself, for scale
    assert np.array_equal(revealed[clean], frames[clean])


def test_reveal_looks_no_further_than_its_window():
    frames, clean, _ = panning_scene()
    _, found = reveal_background(frames, clean, window=1)
    _, found_far = reveal_background(frames, clean, window=12)
    assert found.sum() < found_far.sum()  # 2 px a frame cannot uncover a 20 px strip in one frame


def _reveal_by_whole_frames(frames, clean, window):
    """The flow reveal as it was written first: each frame's chain of flows remapped over the whole frame, for reference."""
    n, h, w, _ = frames.shape
    flow = reveal._BackgroundFlows(frames, clean)
    grid_y, grid_x = np.mgrid[0:h, 0:w].astype(np.float32)
    revealed, found = frames.copy(), np.zeros(clean.shape, bool)
    for t in range(n):
        todo = ~clean[t]
        maps = {+1: (grid_x.copy(), grid_y.copy()), -1: (grid_x.copy(), grid_y.copy())}
        for distance in range(1, window + 1):
            for sign in (+1, -1):
                source = t + sign * distance
                if not 0 <= source < n or not todo.any():
                    continue
                map_x, map_y = maps[sign]
                shift = cv2.remap(flow(source - sign, source), map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
                map_x, map_y = map_x + shift[..., 0], map_y + shift[..., 1]
                maps[sign] = (map_x, map_y)
                inside = (map_x >= 0) & (map_x <= w - 1) & (map_y >= 0) & (map_y <= h - 1)
                seen_clean = cv2.remap(clean[source].astype(np.float32), map_x, map_y, cv2.INTER_LINEAR)
                hit = todo & inside & (seen_clean > reveal.SOURCE_CLEAN_LEVEL)
                warped = cv2.remap(frames[source], map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
                revealed[t][hit], found[t] = warped[hit], found[t] | hit
                todo = todo & ~hit
    return revealed, found


def test_reveal_following_the_targets_alone_gives_the_whole_frame_remaps_values():
    frames, clean, _ = panning_scene(speed=3)
    frames[:, :6] = frames[:, 6:7]  # a strip the flow carries across the image's edge
    expected, expected_found = _reveal_by_whole_frames(frames, clean, 12)
    revealed, found = reveal_background(frames, clean, 12)
    assert np.array_equal(found, expected_found) and found.any()
    assert np.array_equal(revealed, expected)


def test_reveal_of_some_targets_gives_them_what_revealing_all_gives():
    frames, clean, _ = panning_scene()
    targets = np.zeros_like(clean)
    targets[::2, :, ::3] = True  # every other frame, every third column; clean pixels among them too
    revealed_all, found_all = reveal_background(frames, clean, window=12)
    revealed, found = reveal_background(frames, clean, window=12, targets=targets)
    assert np.array_equal(found, found_all & targets) and found.any()
    assert np.array_equal(revealed[found], revealed_all[found])
    assert np.array_equal(revealed[~found], frames[~found])
    with pytest.raises(ValueError, match="targets"):
        reveal_background(frames, clean, window=2, targets=targets[:, :-1])


@pytest.mark.parametrize("case", ["all clean", "nothing clean", "one frame"])
def test_reveal_hard_cases_are_finite_and_find_nothing_to_reveal(case):
    frames, clean, _ = panning_scene(t=4)
    if case == "all clean":
        clean[:] = True
    elif case == "nothing clean":
        clean[:] = False
    else:
        frames, clean = frames[:1], clean[:1]
    revealed, found = reveal_background(frames, clean, window=4)
    assert np.isfinite(revealed).all() and not found.any()
    assert np.array_equal(revealed, frames)


def test_reveal_rejects_a_clean_mask_of_the_wrong_shape():
    frames, clean, _ = panning_scene(t=3)
    with pytest.raises(ValueError, match="does not match"):
        reveal_background(frames, clean[:, :-1], window=2)


def hazy_shifted_scene(shift=(1.6, -1.2), opacity=0.5, h=48, w=56, seed=2):
    """A textured background seen through uniform light smoke, and a revealed background that
    is the true one shifted by ``shift`` (x, y) px: a registration error for alignment to undo."""
    rng = np.random.default_rng(seed)
    coarse = rng.uniform(0, 1, (h // 3, w // 3, 3)).astype(np.float32)
    truth = cv2.resize(coarse, (w, h), interpolation=cv2.INTER_CUBIC).clip(0, 1)
    move = np.float32([[1, 0, shift[0]], [0, 1, shift[1]]])
    revealed = cv2.warpAffine(truth, move, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    frame = (1 - opacity) * truth + opacity * 0.85
    found = np.zeros((h, w), bool)
    found[8:-8, 8:-8] = True
    return frame[None], revealed[None], found[None], truth[None]


def test_alignment_undoes_a_registration_error_through_light_smoke():
    frames, revealed, found, truth = hazy_shifted_scene()
    aligned = align_to_frames(frames, revealed, found, max_shift_px=3.0)
    before, after = psnr(revealed[found], truth[found]), psnr(aligned[found], truth[found])
    assert after > before + 6.0, (before, after)
    assert np.array_equal(aligned[~found], revealed[~found])  # only revealed pixels move


def test_alignment_shifts_no_further_than_its_cap():
    frames, revealed, found, truth = hazy_shifted_scene(shift=(2.0, 0.0))
    capped = align_to_frames(frames, revealed, found, max_shift_px=0.5)
    # a half-pixel move at most: still far from the truth, closer than the 2 px error
    assert (
        psnr(revealed[found], truth[found])
        < psnr(capped[found], truth[found])
        < psnr(align_to_frames(frames, revealed, found, 3.0)[found], truth[found])
    )
    assert np.array_equal(align_to_frames(frames, revealed, found, 0.0), revealed)


@pytest.mark.parametrize("value", [0.0, 1.0])
def test_alignment_of_flat_black_or_saturated_frames_is_finite(value):
    frames = np.full((2, 24, 24, 3), value, np.float32)
    found = np.ones((2, 24, 24), bool)
    aligned = align_to_frames(frames, frames.copy(), found, 3.0)
    assert np.isfinite(aligned).all() and np.allclose(aligned, value)


def test_alignment_rejects_a_negative_cap():
    frames, revealed, found, _ = hazy_shifted_scene()
    with pytest.raises(ValueError, match="max_shift_px"):
        align_to_frames(frames, revealed, found, -1.0)


def test_combine_takes_the_weighted_mean_inside_the_masks_only():
    rng = np.random.default_rng(1)
    frames, network, revealed = (rng.uniform(0, 1, (2, 4, 5, 3)).astype(np.float32) for _ in range(3))
    masks = np.zeros((2, 4, 5), np.float32)
    masks[:, 1:3, 1:4] = 1.0
    network = masks[..., None] * network + (1 - masks[..., None]) * frames
    found = masks > 0
    found[0, 1, 1] = False
    out = combine_backgrounds(frames, masks, network, revealed, found, weight=0.25)
    inside = found & (masks == 1)
    assert np.allclose(out[inside], 0.75 * network[inside] + 0.25 * revealed[inside])
    assert np.array_equal(out[~found], network[~found])
    assert np.array_equal(out[masks == 0], frames[masks == 0])
    assert np.array_equal(combine_backgrounds(frames, masks, network, revealed, found, 0.0), network)


def test_smoke_free_grows_the_soft_support_and_reveal_hidden_reveals_it():
    frames, _, truth = panning_scene()
    masks = np.zeros(frames.shape[:3], np.float32)
    masks[:, :, 24:36] = 1.0
    clean = smoke_free(masks, 4)
    assert not clean[:, :, 20:40].any() and clean[:, :, :20].all() and clean[:, :, 40:].all()
    assert np.array_equal(smoke_free(masks, 0), masks <= 0.01)
    hidden = reveal_hidden(frames, masks, 4, window=12)
    assert np.array_equal(hidden.clean, clean) and not (hidden.found & clean).any()
    assert hidden.found.sum() > 0.5 * (~clean).sum()
    assert psnr(hidden.revealed[hidden.found], truth[hidden.found]) > 25.0
    assert hidden.summary().startswith(f"revealed {hidden.found.sum()} of {(~clean).sum()} hidden pixels")
    none = reveal_hidden(frames, np.zeros_like(masks), 4, window=12)  # nothing hidden: no division by zero
    assert none.summary() == "revealed 0 of 0 hidden pixels (0.0%): 0 by depth, 0 by flow"


# ---- reveal_by_depth ---------------------------------------------------------------------------
PLANE_DEPTH = 3.0
FOCAL_PX = 50.0


def panning_cameras(frames, speed=2):
    """Cameras that film ``panning_scene``: a fronto-parallel plane PLANE_DEPTH away, the camera
    sliding along +x by ``speed`` px of the plane a frame. Returns DepthCameras with the plane's
    depth at every pixel except the band, where the depth is the (nearer) smoke's."""
    t, h, w = frames.shape[:3]
    c2w = np.tile(np.eye(4), (t, 1, 1))
    c2w[:, 0, 3] = np.arange(t) * speed * PLANE_DEPTH / FOCAL_PX
    k = np.tile(np.array([[FOCAL_PX, 0, w / 2], [0, FOCAL_PX, h / 2], [0, 0, 1.0]]), (t, 1, 1))
    depth = np.full((t, h, w), PLANE_DEPTH, np.float32)
    depth[:, :, 24:36] = 0.5 * PLANE_DEPTH  # the opaque band is the surface DUSt3R sees there
    return DepthCameras(c2w, k, depth)


def test_reveal_by_depth_finds_the_exact_background_behind_the_smoke():
    frames, clean, truth = panning_scene()
    cameras = panning_cameras(frames)
    revealed, found = reveal_by_depth(frames, clean, *cameras, window=12)
    assert not (found & clean).any() and np.array_equal(revealed[clean], frames[clean])
    assert found.sum() > 0.6 * (~clean).sum()
    # whole-pixel shifts: no resampling blur and no drift, unlike the chained flow
    assert psnr(revealed[found], truth[found]) > 50.0
    flow_revealed, flow_found = reveal_background(frames, clean, 12)
    both = found & flow_found
    assert psnr(revealed[both], truth[both]) > psnr(flow_revealed[both], truth[both]) + 10.0


def test_reveal_by_depth_on_workers_gives_the_same_bits_and_reports_every_frame(monkeypatch):
    frames, clean, _ = panning_scene()
    cameras = panning_cameras(frames)
    cameras.depth[3, :, 40:] = np.nan  # some pixels unmeasured, so frames differ in their work
    threads = set()
    real_background_depth = reveal._background_depth

    def background_depth(*args):
        threads.add(threading.get_ident())
        return real_background_depth(*args)

    monkeypatch.setattr(reveal, "_background_depth", background_depth)
    alone = reveal_by_depth(frames, clean, *cameras, window=12)
    before = cv2.getNumThreads()
    try:
        for opencv_threads in (1, 2):  # the rule's threads, as runlog.start sets them
            cv2.setNumThreads(opencv_threads)
            threads.clear()
            reported = []

            def on_caller(n):
                reported.append((n, threading.get_ident()))

            side_by_side = reveal_by_depth(frames, clean, *cameras, window=12, progress=on_caller, workers=3)
            assert all(np.array_equal(x, y) for x, y in zip(alone, side_by_side))
            assert len(threads) > 1  # the frames did run side by side
            assert reported == [(1, threading.get_ident())] * len(frames)
    finally:
        cv2.setNumThreads(before)
    assert alone[1].any()


def record_workers(monkeypatch, module) -> list[int]:
    """Wrap ``module.reveal_by_depth`` (its own name for it) to append each call's ``workers`` to the list returned."""
    given = []
    real_reveal_by_depth = module.reveal_by_depth

    def recording(*args, workers=1, **kwargs):
        given.append(workers)
        return real_reveal_by_depth(*args, workers=workers, **kwargs)

    monkeypatch.setattr(module, "reveal_by_depth", recording)
    return given


def test_reveal_hidden_the_dense_extraction_and_the_dehaze_blend_hand_the_depth_reveal_their_workers(monkeypatch):
    frames, _, _ = panning_scene()
    masks = np.zeros(frames.shape[:3], np.float32)
    masks[:, :, 24:36] = 1.0
    given = record_workers(monkeypatch, reveal)
    reveal_hidden(frames, masks, 4, window=12, cameras=panning_cameras(frames), workers=2)
    extract_dense(frames, masks, ExtractConfig(), panning_cameras(frames), workers=2)
    blend_revealed(frames, masks, frames, DehazeConfig(), panning_cameras(frames), workers=2)
    assert given == [2, 2, 2]


def test_reveal_by_depth_skips_a_source_frame_that_sees_something_nearer_there():
    frames, clean, truth = panning_scene()
    cameras = panning_cameras(frames)
    # Frame 7 has a dark occluder (unmasked, half as far) where frame 6's left smoke edge lands.
    occluded = frames.copy()
    occluded[7, :, 10:20] = 0.0
    cameras.depth[7, :, 10:20] = 0.5 * PLANE_DEPTH
    revealed, found = reveal_by_depth(occluded, clean, *cameras, window=12)
    edge = np.zeros(found.shape, bool)
    edge[6, :, 20:22] = True  # seen by frame 7 at columns 18-19, behind the occluder
    assert found[edge].all()
    assert psnr(revealed[edge], truth[edge]) > 50.0  # from frame 8, not the occluder's black
    # without its depth the same occluder would have been taken as the background
    cameras.depth[7, :, 10:20] = PLANE_DEPTH
    fooled, _ = reveal_by_depth(occluded, clean, *cameras, window=12)
    assert np.abs(fooled[edge]).max() == 0.0


def test_reveal_by_depth_without_any_measured_depth_finds_nothing():
    frames, clean, _ = panning_scene()
    cameras = panning_cameras(frames)
    unmeasured = np.full_like(cameras.depth, np.nan)
    revealed, found = reveal_by_depth(frames, clean, cameras.c2w, cameras.K, unmeasured, window=12)
    assert not found.any() and np.array_equal(revealed, frames)
    with pytest.raises(ValueError, match="depth"):
        reveal_by_depth(frames, clean, cameras.c2w, cameras.K, unmeasured[:, :-1], window=12)


def test_reveal_hidden_by_depth_when_given_cameras():
    frames, _, truth = panning_scene()
    masks = np.zeros(frames.shape[:3], np.float32)
    masks[:, :, 24:36] = 1.0
    hidden = reveal_hidden(frames, masks, 4, window=12, cameras=panning_cameras(frames))
    assert np.array_equal(hidden.by_depth, hidden.found) and hidden.summary().endswith(", 0 by flow")
    assert psnr(hidden.revealed[hidden.found], truth[hidden.found]) > 50.0


def test_reveal_hidden_fills_by_flow_what_a_partial_depth_misses():
    frames, _, truth = panning_scene()
    masks = np.zeros(frames.shape[:3], np.float32)
    masks[:, :, 24:36] = 1.0
    cameras = panning_cameras(frames)
    cameras.depth[:, 16:] = np.nan  # measured on the top rows only, as a plane sweep's may be
    full = reveal_hidden(frames, masks, 4, window=12, cameras=panning_cameras(frames))
    hidden = reveal_hidden(frames, masks, 4, window=12, cameras=cameras)
    by_flow = hidden.found & ~hidden.by_depth
    assert hidden.by_depth.any() and by_flow.any() and not (hidden.by_depth & ~full.found).any()
    assert hidden.found.sum() >= 0.9 * full.found.sum()  # the flow finds most of what the depth missed
    assert psnr(hidden.revealed[hidden.by_depth], truth[hidden.by_depth]) > 50.0
    assert psnr(hidden.revealed[by_flow], truth[by_flow]) > 25.0
    assert np.isfinite(hidden.revealed).all()


def test_sample_at_takes_more_points_than_remap_takes_rows():
    from wildsmoke.clean.reveal import sample_at

    rng = np.random.default_rng(3)
    image = rng.uniform(0, 1, (40, 50, 3)).astype(np.float32)
    n = 40_000  # over SHRT_MAX: one column of n rows is what cv2.remap refuses
    x = rng.uniform(0, 49, n).astype(np.float32)
    y = rng.uniform(0, 39, n).astype(np.float32)
    colour = sample_at(image, x, y, cv2.INTER_LINEAR)
    assert colour.shape == (n, 3)
    chunks = [
        cv2.remap(image, x[i : i + 20_000, None], y[i : i + 20_000, None], cv2.INTER_LINEAR)[:, 0] for i in range(0, n, 20_000)
    ]  # one column each, as reveal_by_depth sampled before
    np.testing.assert_array_equal(colour, np.concatenate(chunks))
    nearest = sample_at(image[..., 0], np.array([1.2, 48.7], np.float32), np.array([0.4, 38.6], np.float32), cv2.INTER_NEAREST)
    np.testing.assert_array_equal(nearest, [image[0, 1, 0], image[39, 49, 0]])


def test_combine_backgrounds_frame_by_frame_is_the_whole_clip_formula():
    rng = np.random.default_rng(9)
    frames, network, revealed = (rng.random((5, 6, 7, 3), dtype=np.float32) for _ in range(3))
    masks, found = rng.random((5, 6, 7), dtype=np.float32), rng.random((5, 6, 7)) > 0.4
    for weight in (np.float32(0.3), np.where(found, np.float32(0.8), np.float32(0.3))):
        w = weight if np.ndim(weight) == 0 else weight[..., None]
        m = masks[..., None]
        whole = np.where(found[..., None], (1.0 - w) * network + w * (m * revealed + (1.0 - m) * frames), network)
        out = combine_backgrounds(frames, masks, network, revealed, found, weight)
        np.testing.assert_array_equal(out, whole.astype(np.float32))


def test_background_depth_takes_the_median_of_the_frames_that_reach_a_pixel():
    # one pixel reached by 1..6 frames (the rest reach another): np.median of those depths, even counts included
    from wildsmoke.clean.reveal import _background_depth

    rng = np.random.default_rng(0)
    c2w = np.eye(4)
    k = np.array([[10.0, 0, 2.0], [0, 10.0, 2.0], [0, 0, 1]])
    for reached in range(1, 7):
        depths = rng.uniform(1.0, 5.0, reached)
        clouds = [np.array([[0.0, 0.0, -d]]) for d in depths]  # on the optical axis: pixel (2, 2) of 4 x 4
        clouds += [np.array([[0.3 * 3.0, 0.3 * 3.0, -3.0]])] * (6 - reached)  # another pixel
        got = _background_depth(clouds, c2w, k, 4, 4)[2, 2]
        assert got == pytest.approx(np.median(depths), rel=1e-5), reached
