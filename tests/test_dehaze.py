"""Tests of wildsmoke.clean.dehaze: official DehazeFormer-T layout and checkpoints, the dark channel
prior, fine-tuning on synthetic blends, background recovery and the hard cases."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

from wildsmoke.clean.dehaze.fine_tuning import DehazeConfig, atmospheric_light, dark_channel, fine_tune, recover_background
from wildsmoke.clean.dehaze.network import adapt_official_state_dict, dehazeformer_t, load_official_weights
from wildsmoke.core.device import torch_threads

# Tiny, fast settings for the synthetic scenes below (the defaults are sized for real videos).
FAST = DehazeConfig(iterations=3, batch=2, crop=32, warmup=1)


def smoky_scene(t=3, h=32, w=32, smoke=(0.8, 0.8, 0.8), opacity=0.6, seed=0):
    """Frames ``(t, h, w, 3)`` of a textured background behind a blob of smoke, soft masks, the
    clean background, and the true opacity (``I = J (1 - S) + A S``)."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    texture = 0.35 + 0.2 * np.sin(xx / 2.0)[..., None] * np.array([1.0, 0.6, 0.3], np.float32)
    backgrounds, opacities = [], []
    for k in range(t):
        shift = 2 * k
        backgrounds.append(np.roll(texture, shift, axis=1) + rng.uniform(-0.03, 0.03, (h, w, 3)))
        r2 = ((yy - h / 2) / (h / 5)) ** 2 + ((xx - w / 2 - k) / (w / 7)) ** 2
        opacities.append(opacity * np.exp(-r2))
    background = np.clip(np.stack(backgrounds), 0, 1).astype(np.float32)
    s = np.stack(opacities).astype(np.float32)
    frames = background * (1 - s[..., None]) + np.asarray(smoke, np.float32) * s[..., None]
    masks = (s > 0.03).astype(np.float32)
    return frames.astype(np.float32), masks, background, s


# --- layout and checkpoints --------------------------------------------------------------
def test_official_layout_parameter_count_and_keys():
    model = dehazeformer_t()
    # The paper's table gives 0.686M for DehazeFormer-T: 686,444 conv/linear parameters
    # (what its FLOPs counter sees) plus 960 RLN affine parameters (2 x 48 x 2 + 4 x 96 x 2).
    assert sum(p.numel() for p in model.parameters()) == 687_404
    state = model.state_dict()
    assert len(state) == 258
    expected = {
        "patch_embed.proj.weight": (24, 3, 3, 3),
        "layer1.blocks.0.attn.conv.weight": (24, 1, 5, 5),
        "layer1.blocks.3.mlp.mlp.0.weight": (48, 24, 1, 1),
        "patch_merge1.proj.weight": (48, 24, 2, 2),
        "layer2.blocks.2.norm1.meta1.weight": (48, 1, 1, 1),
        "layer2.blocks.3.attn.QK.weight": (96, 48, 1, 1),
        "layer3.blocks.0.attn.attn.relative_positions": (64, 64, 2),
        "layer3.blocks.1.attn.attn.meta.2.weight": (6, 256),
        "patch_split1.proj.0.weight": (192, 96, 1, 1),
        "fusion1.mlp.0.weight": (6, 48, 1, 1),
        "fusion2.mlp.2.weight": (48, 4, 1, 1),
        "layer5.blocks.1.mlp.mlp.2.weight": (24, 48, 1, 1),
        "patch_unembed.proj.0.weight": (4, 24, 3, 3),
    }
    for key, shape in expected.items():
        assert tuple(state[key].shape) == shape, key
    # attention only in the last half of layer 2 and in all of layer 3 (attn_ratio [0, 1/2, 1, 0, 0])
    assert "layer2.blocks.1.attn.QK.weight" not in state
    assert "layer1.blocks.0.norm1.weight" not in state
    assert not any(k.startswith(("layer4", "layer5")) and ".QK." in k for k in state)


def _randomised(model, seed=3):
    """Perturb every float tensor so that the network is far from its identity initialisation."""
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in model.parameters():
            p.add_(0.05 * torch.randn(p.shape, generator=gen))
    return model


def test_checkpoint_round_trip_through_torch_save(tmp_path: Path):
    source = _randomised(dehazeformer_t(seed=1)).eval()
    official = {"state_dict": {"module." + k: v for k, v in source.state_dict().items()}}
    path = tmp_path / "dehazeformer-t.pth"
    torch.save(official, path)
    raw = torch.load(path, map_location="cpu", weights_only=True)
    target = dehazeformer_t(seed=2).eval()
    x = torch.rand(1, 3, 46, 38) * 2 - 1  # not multiples of 4: padded inside, cropped back
    assert not torch.allclose(target(x), source(x))
    load_official_weights(target, raw)
    with torch.no_grad():
        assert torch.equal(target(x), source(x))
        assert not torch.allclose(source(x), x)  # the randomised network is not the identity


def test_adapt_accepts_a_bare_state_dict_with_or_without_prefix():
    state = dehazeformer_t().state_dict()
    bare = adapt_official_state_dict(state)
    prefixed = adapt_official_state_dict({"module." + k: v for k, v in state.items()})
    assert list(bare) == list(state) == list(prefixed)


def test_wrong_shape_missing_and_unexpected_keys_are_named():
    model = dehazeformer_t()
    state = {"module." + k: v.clone() for k, v in model.state_dict().items()}
    state["module.skip1.weight"] = torch.zeros(24, 24, 3, 3)
    del state["module.layer3.blocks.2.attn.QK.bias"]
    state["module.extra.weight"] = torch.zeros(1)
    with pytest.raises(ValueError) as err:
        load_official_weights(model, {"state_dict": state})
    message = str(err.value)
    assert "skip1.weight" in message and "(24, 24, 3, 3)" in message
    assert "layer3.blocks.2.attn.QK.bias" in message
    assert "extra.weight" in message
    with pytest.raises(ValueError, match="mapping"):
        adapt_official_state_dict([1, 2])


# --- atmospheric light ------------------------------------------------------------------------
def test_atmospheric_light_is_the_smoke_colour_not_a_lamp():
    smoke = (0.7, 0.72, 0.78)
    frames, masks, _, _ = smoky_scene(t=2, h=48, w=48, smoke=smoke, opacity=0.97)
    frames[:, :8, :8] = 1.0  # a lamp outside the masks
    a = atmospheric_light(frames, masks, DehazeConfig(dark_patch=3))
    assert a.shape == (3,) and a.dtype == np.float32
    np.testing.assert_allclose(a, smoke, atol=0.03)
    # unrestricted (no smoke in the masks), the dark channel prior picks the lamp
    np.testing.assert_allclose(atmospheric_light(frames, np.zeros_like(masks)), 1.0, atol=1e-6)


def test_dark_channel_known_answer():
    image = np.full((9, 9, 3), 0.8, np.float32)
    image[4, 4, 1] = 0.1
    dark = dark_channel(image, 3)
    assert dark[4, 4] == pytest.approx(0.1) and dark[3, 5] == pytest.approx(0.1)
    assert dark[0, 0] == pytest.approx(0.8) and dark[4, 6] == pytest.approx(0.8)


# --- fine-tuning and recovery ---------------------------------------------------------------------
def test_fine_tune_reduces_the_loss_and_is_deterministic():
    frames, masks, _, _ = smoky_scene(t=4)
    config = dataclasses.replace(FAST, iterations=30, lr=3e-3, warmup=3)
    a = atmospheric_light(frames, masks, config)
    curves = []
    for _ in range(2):
        model = dehazeformer_t(seed=0)
        calls = []
        curves.append(fine_tune(model, frames, masks, a, config, progress=calls.append))
        assert calls == [1] * 30
    first, second = curves
    assert first == second
    assert np.mean(first[-5:]) < 0.8 * np.mean(first[:5])


def test_recover_background_keeps_the_frame_outside_the_masks():
    frames, masks, _, _ = smoky_scene(t=3, h=37, w=29)
    masks[1] = 0.0  # a frame without smoke: not run, counted as done first
    model = _randomised(dehazeformer_t())
    done = []
    out = recover_background(model, frames, masks, FAST, progress=done.append)
    assert done[0] == 1 and sum(done) == 3
    assert out.shape == frames.shape and out.dtype == np.float32
    outside = masks == 0
    np.testing.assert_array_equal(out[outside], frames[outside])
    assert np.abs(out[masks == 1] - frames[masks == 1]).max() > 1e-3
    assert np.isfinite(out).all() and out.min() >= 0 and out.max() <= 1


def test_the_background_has_the_same_bits_for_any_workers_and_caller_threads():
    """Frames large enough for torch to split a convolution over threads (96x160); several batches."""
    frames, masks, _, _ = smoky_scene(t=6, h=96, w=160)
    model = _randomised(dehazeformer_t())
    config = dataclasses.replace(FAST, inference_batch=2)
    runs = []
    for caller_threads, workers in ((1, 1), (2, 2), (2, 3)):
        with torch_threads(caller_threads):
            done = []
            runs.append(recover_background(model, frames, masks, config, progress=done.append, workers=workers))
            assert sum(done) == len(frames)
            assert torch.get_num_threads() == caller_threads  # restored after the pass
    for other in runs[1:]:
        np.testing.assert_array_equal(other, runs[0])


def test_the_fine_tuning_curve_does_not_depend_on_the_caller_threads():
    frames, masks, _, _ = smoky_scene(t=3, h=96, w=160)
    config = dataclasses.replace(FAST, iterations=4, crop=96)
    a = atmospheric_light(frames, masks, config)
    curves = []
    for caller_threads in (1, 2):
        with torch_threads(caller_threads):
            curves.append(fine_tune(dehazeformer_t(seed=0), frames, masks, a, config))
    assert curves[0] == curves[1]


def test_identity_network_inverts_nothing():
    # the from-scratch initialisation is the identity (K = B = 0)
    model = dehazeformer_t().eval()
    x = torch.rand(2, 3, 32, 40) * 2 - 1
    with torch.no_grad():
        assert torch.equal(model(x), x)


# --- hard cases --------------------------------------------------------------------------------------
def test_empty_masks_return_the_frames_and_train_nothing():
    frames, _, _, _ = smoky_scene(t=2)
    empty = np.zeros(frames.shape[:3], np.float32)
    model = dehazeformer_t()
    a = atmospheric_light(frames, empty, FAST)
    assert np.isfinite(a).all()
    assert fine_tune(model, frames, empty, a, FAST) == []
    np.testing.assert_array_equal(recover_background(model, frames, empty, FAST), frames)


def test_full_frame_masks_raise_a_clear_error():
    frames, _, _, _ = smoky_scene(t=2)
    full = np.ones(frames.shape[:3], np.float32)
    a = atmospheric_light(frames, full, FAST)
    with pytest.raises(ValueError, match="no smoke-free pixels"):
        fine_tune(dehazeformer_t(), frames, full, a, FAST)


@pytest.mark.parametrize("level", [0.0, 1.0])
def test_black_and_saturated_frames_stay_finite(level):
    frames, masks, _, _ = smoky_scene(t=2)
    frames = np.full_like(frames, level)
    a = atmospheric_light(frames, masks, FAST)
    np.testing.assert_allclose(a, level)
    model = dehazeformer_t()
    losses = fine_tune(model, frames, masks, a, FAST)
    assert len(losses) == FAST.iterations and np.isfinite(losses).all()
    out = recover_background(model, frames, masks, FAST)
    assert np.isfinite(out).all() and out.min() >= 0 and out.max() <= 1


def test_background_equal_to_the_smoke_colour_stays_finite():
    frames, masks, _, _ = smoky_scene(t=2, smoke=(0.5, 0.5, 0.5))
    frames[:] = 0.5  # I_clean == A: smoke is invisible, the inversion is degenerate
    model = dehazeformer_t()
    a = atmospheric_light(frames, masks, FAST)
    assert np.isfinite(fine_tune(model, frames, masks, a, FAST)).all()
    out = recover_background(model, frames, masks, FAST)
    assert np.isfinite(out).all() and out.min() >= 0 and out.max() <= 1


def test_bad_shapes_are_rejected():
    frames, masks, _, _ = smoky_scene(t=2)
    with pytest.raises(ValueError, match="masks"):
        atmospheric_light(frames, masks[:, :-1], FAST)
    with pytest.raises(ValueError, match="frames"):
        recover_background(dehazeformer_t(), frames[..., :2], masks, FAST)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
def test_cuda_matches_cpu():
    frames, masks, _, _ = smoky_scene(t=2)
    model = _randomised(dehazeformer_t())
    cpu = recover_background(model, frames, masks, FAST, "cpu")
    gpu = recover_background(model, frames, masks, FAST, "cuda")
    np.testing.assert_allclose(gpu, cpu, atol=1e-4)
    a = atmospheric_light(frames, masks, FAST)
    assert np.isfinite(fine_tune(model, frames, masks, a, FAST, "cuda")).all()


# --- the toy scene (reads /work/shared/data; run with -m slow) ----------------------------------------
DATA = Path(__file__).resolve().parents[1] / ".." / "shared" / "data"


@pytest.mark.slow
def test_toy_scene_background_and_opacity():
    cv2 = pytest.importorskip("cv2")
    from wildsmoke.core.metrics import psnr

    scene = DATA / "toy"
    if not scene.exists():
        pytest.skip(f"no test data at {scene}")
    capture = cv2.VideoCapture(str(scene / "video.mp4"))
    frames = []
    while True:
        ok, bgr = capture.read()
        if not ok:
            break
        frames.append(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
    frames = np.stack(frames).astype(np.float32) / 255
    gt = np.load(scene / "gt.npz")
    alpha = gt["alpha_input"].astype(np.float32)
    background = gt["background"].astype(np.float32) / 255
    masks = np.stack([cv2.GaussianBlur((a > 0.03).astype(np.float32), (0, 0), 1.5) for a in alpha])
    config = DehazeConfig()
    a = atmospheric_light(frames, masks, config)
    model = dehazeformer_t(config.seed)
    fine_tune(model, frames, masks, a, config)
    clean = recover_background(model, frames, masks, config)
    d = clean - a
    s = np.clip(1 - ((frames - a) * d).sum(-1) / np.maximum((d * d).sum(-1), 1e-6), 0, 1)
    assert psnr(clean, background, alpha > 0.03) >= 22.0
    assert psnr(s, alpha) >= 25.0


def test_config_refuses_an_unknown_reveal_method_and_weights_out_of_range():
    with pytest.raises(ValueError, match=r"reveal_method = 'dust3r'.*depth.*flow"):
        DehazeConfig(reveal_method="dust3r")
    with pytest.raises(ValueError, match=r"depth_reveal_weight = 1.5: expected <= 1"):
        DehazeConfig(depth_reveal_weight=1.5)


def test_the_preview_rows_are_the_strips_frames_and_never_a_copy_of_the_clip():
    from wildsmoke.clean.dehaze.fine_tuning import RevealedBackground, _check_video, preview_rows
    from wildsmoke.core.preview import overlay, strip

    rng = np.random.default_rng(4)
    frames, network = rng.random((20, 6, 8, 3), dtype=np.float32), rng.random((20, 6, 8, 3), dtype=np.float32)
    background, found = rng.random((20, 6, 8, 3), dtype=np.float32), rng.random((20, 6, 8)) > 0.5
    blended = RevealedBackground(background, frames[::-1].copy(), found, "")
    whole = strip([frames, network, overlay(blended.revealed, blended.found), blended.background])
    np.testing.assert_array_equal(strip(preview_rows(frames, network, blended)), whole)
    assert all(len(row) == 6 for row in preview_rows(frames, network, blended))
    masks = rng.random((20, 6, 8), dtype=np.float32)
    checked, checked_masks = _check_video(frames, masks)
    assert checked is frames and checked_masks is masks  # within [0, 1]: no copy
    out_of_range, _ = _check_video(frames * 2.0, masks)
    assert out_of_range.max() == 1.0 and out_of_range.min() >= 0.0
