"""Dehazing for background removal under light smoke (paper sec. 3.1 (b)). No file I/O.

Pipeline: atmospheric light ``A`` by the dark channel prior inside the smoke masks ->
a DehazeFormer-T fine-tuned per video on synthetic blends ``I~ = I_clean (1 - S~) + A S~``
made from the video's own smoke-free pixels -> the clean background behind the smoke.

Images are float32 RGB in [0, 1], ``(T, H, W, 3)``; masks are soft, ``(T, H, W)`` in [0, 1]
(> 0.5 = smoke). The network works in the official [-1, 1] range (``2 I - 1``) so that
official checkpoints apply unchanged.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import cv2
import numpy as np
import torch
from torch import nn

from wildsmoke.clean.dehaze.network import PAD_MULTIPLE, pad_reflect
from wildsmoke.clean.reveal import (
    REVEAL_METHODS,
    DepthCameras,
    align_to_frames,
    combine_backgrounds,
    reveal_hidden,
    smoke_free,
)
from wildsmoke.core.device import torch_threads
from wildsmoke.core.imaging import SMOKE_MASK_LEVEL
from wildsmoke.core.optim import Adam
from wildsmoke.core.preview import overlay, pick_frames
from wildsmoke.settings import check_settings, setting

# --- named constants (thresholds and guards) -------------------------------------------
# torch threads of the fine-tuning and of each batch of the network pass on the CPU: a convolution's
# bits depend on how many threads share it, so the background does not depend on the rule's threads
# (the network pass runs batches side by side instead: recover_background's ``workers``).
CPU_THREADS = 1

# Synthetic-blend crops are placed on a pixel where the coarse smoke is above this share of its maximum.
CROP_SMOKE_FRACTION = 0.5

# Atmospheric light floor (per channel) in the dark channel of I / A: black frames give A = 0.
ATMOSPHERIC_FLOOR = 1e-3

# Floor of the loss normaliser (number of weighted pixel-channels); a batch without any
# smoke-free pixel then contributes zero loss instead of 0/0.
LOSS_WEIGHT_FLOOR = 1.0

# Tries to find a training crop with enough smoke-free pixels before taking the last one.
CROP_TRIES = 20


@dataclass(frozen=True)
class DehazeConfig:
    """Per-video dehazing settings (unit and range of each field in its comment)."""

    # atmospheric light by the dark channel prior
    dark_patch: int = setting(5, "min-filter size of the dark channel", unit="px", minimum=1, maximum=63)
    dark_top_fraction: float = setting(
        0.001, "fraction of in-mask pixels: brightest dark-channel pixels averaged into A", minimum=1e-05, maximum=0.1
    )
    dcp_omega: float = setting(0.95, "He's haze-keeping factor, S~ = omega * dark(I / A) inside the masks", minimum=0, maximum=1)
    coarse_blur_px: float = setting(
        1.5, "Gaussian sigma that smooths S~ (the prior's patch blockiness)", unit="px", minimum=0, maximum=16
    )
    opacity_gain_min: float = setting(0.6, "lowest random gain on a pasted S~", minimum=0, maximum=4)
    opacity_gain_max: float = setting(1.4, "highest random gain on a pasted S~", minimum=0, maximum=4)
    max_opacity: float = setting(0.95, "S~ is clipped here (the background must stay visible)", minimum=0, maximum=0.99)
    scale_min: float = setting(0.8, "lowest random zoom of a pasted S~", minimum=0.25, maximum=4)
    scale_max: float = setting(1.25, "highest random zoom of a pasted S~", minimum=0.25, maximum=4)
    smoke_shading: float = setting(
        0.1, "relative amplitude of smooth smoke-colour variation (self-shadowing)", minimum=0, maximum=0.5
    )
    clean_margin_px: int = setting(
        3, "masks grow by this before their complement counts as smoke-free", unit="px", minimum=0, maximum=32
    )
    smokes_per_crop: int = setting(2, "coarse-opacity crops composited (over each other) per training crop", minimum=1, maximum=8)
    min_clean_fraction: float = setting(
        0.25, "a training crop needs at least this share of smoke-free pixels", minimum=0, maximum=1
    )
    iterations: int = setting(300, "optimiser steps", minimum=0, maximum=100000)
    batch: int = setting(4, "crops per step", minimum=1, maximum=256)
    crop: int = setting(64, "training crop side (smaller frames use the whole frame)", unit="px", minimum=8, maximum=1024)
    lr: float = setting(4e-3, "AdamW peak learning rate", minimum=1e-06, maximum=0.1)
    weight_decay: float = setting(0.01, "AdamW decoupled weight decay", minimum=0, maximum=1)
    grad_clip: float = setting(1.0, "gradient norm clip (guards the high learning rate)", minimum=0.001, maximum=1000.0)
    warmup: int = setting(20, "steps of linear learning-rate warm-up (cosine decay after)", minimum=0, maximum=10000)
    seed: int = setting(0, "seeds the crop/smoke sampling", minimum=0, maximum=2147483647)
    inference_batch: int = setting(4, "frames per forward pass", minimum=1, maximum=256)
    flip_average: bool = setting(True, "average the network on the frame and its mirror image (2x inference cost)")
    reveal_window: int = setting(
        32,
        "frames each way searched for the background motion reveals (0 = network only)",
        unit="frames",
        minimum=0,
        maximum=10000,
    )
    # the chained flow drifts, and the drift shows as a seam in the extracted smoke
    reveal_align_px: float = setting(
        3.0,
        "largest shift re-registering the revealed background to each frame (0 = off)",
        unit="px",
        minimum=0,
        maximum=16,
    )
    # the network's smoke residue biases S; the revealed background's misalignment is noise that the
    # extraction's window averages out: aligned, 0.8 balanced the two best (bench/measure_extraction.py)
    reveal_weight: float = setting(
        0.8,
        "the flow-revealed background's share in the blend with the network's",
        minimum=0,
        maximum=1,
    )
    reveal_method: str = setting(
        "depth",
        "background behind the smoke: by the cameras' depth where measured, the rest by flow; or all by flow",
        choices=REVEAL_METHODS,
    )
    # not misaligned, so the network adds only its smoke residue: the revealed view alone gave the best smoke
    depth_reveal_weight: float = setting(
        1.0,
        "the depth-revealed background's share in the blend with the network's",
        minimum=0,
        maximum=1,
    )

    def __post_init__(self):
        check_settings(self)
        if self.dark_patch % 2 == 0:
            raise ValueError(f"DehazeConfig.dark_patch must be odd, got {self.dark_patch}")
        for low, high in (("opacity_gain_min", "opacity_gain_max"), ("scale_min", "scale_max")):
            if getattr(self, low) > getattr(self, high):
                raise ValueError(f"DehazeConfig.{low} must not exceed {high}")


# --- atmospheric light and the coarse opacity ------------------------------------------------
def _check_video(frames: np.ndarray, masks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Validate ``frames (T, H, W, 3)`` and ``masks (T, H, W)``; return float32 copies clipped to [0, 1]."""
    frames = np.asarray(frames, np.float32)
    masks = np.asarray(masks, np.float32)
    if frames.ndim != 4 or frames.shape[-1] != 3:
        raise ValueError(f"frames must be (T, H, W, 3), got {frames.shape}")
    if masks.shape != frames.shape[:3]:
        raise ValueError(f"masks must be (T, H, W) = {frames.shape[:3]}, got {masks.shape}")
    if not (np.isfinite(frames).all() and np.isfinite(masks).all()):
        raise ValueError("frames and masks must be finite")
    return _within_unit(frames), _within_unit(masks)


def _within_unit(a: np.ndarray) -> np.ndarray:
    """``a`` clipped to [0, 1]; ``a`` itself when it is within already (no copy of a whole clip)."""
    return a if a.size == 0 or (a.min() >= 0.0 and a.max() <= 1.0) else np.clip(a, 0.0, 1.0)


def dark_channel(image: np.ndarray, patch: int) -> np.ndarray:
    """Dark channel ``min over a patch x patch window of min over RGB``: ``(H, W, 3)`` -> ``(H, W)``."""
    return cv2.erode(np.ascontiguousarray(image.min(axis=-1)), np.ones((patch, patch), np.uint8), borderType=cv2.BORDER_REPLICATE)


def atmospheric_light(frames: np.ndarray, masks: np.ndarray, config: DehazeConfig = DehazeConfig()) -> np.ndarray:
    """Atmospheric light ``A (3,)`` (float32, [0, 1]) by the dark channel prior, inside the smoke.

    He et al. 2009: the brightest ``dark_top_fraction`` of the dark channel marks the most
    haze-opaque pixels; their mean colour (more robust to video noise than He's single
    brightest pixel) is A. Candidates are restricted to the smoke masks (> 0.5) because A
    must be the smoke's own colour: sky, lamps or white walls in the background would
    otherwise win the brightest-dark-channel contest. With empty masks (no smoke, so A
    multiplies nothing) the whole frames are used.
    """
    frames, masks = _check_video(frames, masks)
    dark = np.stack([dark_channel(f, config.dark_patch) for f in frames])
    inside = masks > SMOKE_MASK_LEVEL
    if not inside.any():
        inside = np.ones_like(inside)
    values = dark[inside]
    count = max(1, int(round(config.dark_top_fraction * values.size)))
    top = np.argpartition(values, values.size - count)[values.size - count :]
    return frames[inside][top].mean(axis=0).astype(np.float32)


def coarse_opacity(frames: np.ndarray, masks: np.ndarray, A: np.ndarray, config: DehazeConfig) -> np.ndarray:
    """Coarse smoke opacity ``S~ (T, H, W)`` in [0, max_opacity] from the dark channel prior.

    ``S~ = omega * dark(I / A)`` (He's transmission ``1 - S~``), kept inside the soft masks
    and smoothed. It overestimates over bright backgrounds, which only widens the range of
    opacities the network is trained on; only its shapes and texture are reused.
    """
    A = np.maximum(np.asarray(A, np.float32), ATMOSPHERIC_FLOOR)  # guard I / A
    out = np.empty(masks.shape, np.float32)
    for t, (frame, mask) in enumerate(zip(frames, masks)):
        s = config.dcp_omega * dark_channel(frame / A, config.dark_patch) * mask
        if config.coarse_blur_px > 0:
            s = cv2.GaussianBlur(s, (0, 0), config.coarse_blur_px)
        out[t] = np.clip(s, 0.0, config.max_opacity)
    return out


# --- fine-tuning on synthetic blends ------------------------------------------------------------------
def _to_net(images: np.ndarray, device: torch.device) -> torch.Tensor:
    """``(B, H, W, 3)`` in [0, 1] -> ``(B, 3, H, W)`` in the network's [-1, 1]."""
    return torch.from_numpy(np.ascontiguousarray(images)).to(device).permute(0, 3, 1, 2) * 2.0 - 1.0


def _from_net(x: torch.Tensor) -> np.ndarray:
    """``(B, 3, H, W)`` in [-1, 1] -> ``(B, H, W, 3)`` float32 in [0, 1] (clipped)."""
    return ((x.detach().float().clamp(-1.0, 1.0) + 1.0) * 0.5).permute(0, 2, 3, 1).cpu().numpy()


def _run(model: nn.Module, x: torch.Tensor) -> torch.Tensor:
    """Network on ``(B, 3, H, W)`` of any size: reflect-pad to ``PAD_MULTIPLE``, crop back."""
    h, w = x.shape[2:]
    return model(pad_reflect(x, PAD_MULTIPLE))[:, :, :h, :w]


def _smooth_noise(rng: np.random.Generator, size: int) -> np.ndarray:
    """Smooth random field ``(size, size)`` in [-1, 1] (a 3x3 grid of uniforms, bicubic up-sampled)."""
    grid = rng.uniform(-1.0, 1.0, (3, 3)).astype(np.float32)
    return np.clip(cv2.resize(grid, (size, size), interpolation=cv2.INTER_CUBIC), -1.0, 1.0)


class _BlendSampler:
    """Draws synthetic training pairs ``(I~, I_clean, weight)`` from one video.

    ``I_clean``: a crop of a frame; ``weight``: 1 where that crop is smoke-free (loss only there);
    ``I~ = I_clean (1 - S~) + A (1 + shading) S~`` with ``S~`` a crop of another frame's coarse
    opacity, flipped, zoomed, shifted onto the crop and scaled by a random gain.
    """

    def __init__(self, frames, clean, coarse, A, config: DehazeConfig):
        self.frames, self.clean, self.coarse, self.A, self.cfg = frames, clean, coarse, A, config
        self.rng = np.random.default_rng(config.seed)
        _, h, w, _ = frames.shape
        self.crop_h, self.crop_w = min(config.crop, h), min(config.crop, w)
        self.targets = np.flatnonzero(clean.any(axis=(1, 2)))
        # frames whose coarse opacity has any smoke (none in black frames: then blends are clean)
        self.sources = np.flatnonzero(coarse.max(axis=(1, 2)) > 0.0)

    def _target(self) -> tuple[np.ndarray, np.ndarray]:
        """A crop of a frame with (if possible) at least ``min_clean_fraction`` smoke-free pixels."""
        _, h, w, _ = self.frames.shape
        ch, cw = self.crop_h, self.crop_w
        for _ in range(CROP_TRIES):
            t = self.rng.choice(self.targets)
            y, x = self.rng.integers(0, h - ch + 1), self.rng.integers(0, w - cw + 1)
            weight = self.clean[t, y : y + ch, x : x + cw]
            if weight.mean() >= self.cfg.min_clean_fraction:
                break
        return self.frames[t, y : y + ch, x : x + cw], weight.astype(np.float32)

    def _opacity(self) -> np.ndarray:
        """A coarse-opacity crop ``(ch, cw)``: flipped, zoomed, a smoke pixel moved to a random spot."""
        cfg, rng = self.cfg, self.rng
        ch, cw = self.crop_h, self.crop_w
        if len(self.sources) == 0:
            return np.zeros((ch, cw), np.float32)
        s = self.coarse[rng.choice(self.sources)]
        if rng.random() < 0.5:
            s = s[:, ::-1]
        zoom = float(np.exp(rng.uniform(np.log(cfg.scale_min), np.log(cfg.scale_max))))
        s = cv2.resize(np.ascontiguousarray(s), None, fx=zoom, fy=zoom, interpolation=cv2.INTER_LINEAR)
        ys, xs = np.nonzero(s > CROP_SMOKE_FRACTION * s.max())
        k = rng.integers(len(ys))
        y0 = ys[k] - rng.integers(0, ch)  # the chosen smoke pixel lands at a random crop position
        x0 = xs[k] - rng.integers(0, cw)
        out = np.zeros((ch, cw), np.float32)
        sy, sx = max(y0, 0), max(x0, 0)
        ey, ex = min(y0 + ch, s.shape[0]), min(x0 + cw, s.shape[1])
        out[sy - y0 : ey - y0, sx - x0 : ex - x0] = s[sy:ey, sx:ex]
        gain = rng.uniform(cfg.opacity_gain_min, cfg.opacity_gain_max)
        return np.clip(out * gain, 0.0, cfg.max_opacity)

    def sample(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One pair: ``I~ (ch, cw, 3)``, ``I_clean (ch, cw, 3)``, ``weight (ch, cw)``."""
        clean, weight = self._target()
        s = 1.0 - np.prod([1.0 - self._opacity() for _ in range(self.cfg.smokes_per_crop)], axis=0)[..., None]
        shading = 1.0 + self.cfg.smoke_shading * _smooth_noise(self.rng, max(self.crop_h, self.crop_w))
        colour = self.A * shading[: self.crop_h, : self.crop_w, None]
        hazy = np.clip(clean * (1.0 - s) + colour * s, 0.0, 1.0)
        if self.rng.random() < 0.5:
            hazy, clean, weight = hazy[:, ::-1], clean[:, ::-1], weight[:, ::-1]
        return hazy, clean, weight

    def batch(self, size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``size`` pairs stacked: ``(B, ch, cw, 3)``, ``(B, ch, cw, 3)``, ``(B, ch, cw)``."""
        hazy, clean, weight = zip(*(self.sample() for _ in range(size)))
        return np.stack(hazy), np.stack(clean), np.stack(weight)


def fine_tune(
    model: nn.Module,
    frames: np.ndarray,
    masks: np.ndarray,
    A: np.ndarray,
    config: DehazeConfig = DehazeConfig(),
    device: str | torch.device = "cpu",
    progress: Callable[[int], object] | None = None,
) -> list[float]:
    """Fine-tune ``model`` in place on synthetic blends from this video; return the loss per step.

    ``frames (T, H, W, 3)``, ``masks (T, H, W)`` soft, ``A (3,)``. The loss is the L1 error
    (in the network's [-1, 1] units) over smoke-free pixels only. Raises ValueError when no
    pixel is smoke-free (full-frame masks); with empty masks there is no smoke to imitate, the
    model is left as it is and the curve is empty. ``progress(n)`` is called after each step.
    Torch runs on :data:`CPU_THREADS` threads, whatever the caller's.
    """
    frames, masks = _check_video(frames, masks)
    A = np.clip(np.asarray(A, np.float32).reshape(3), 0.0, 1.0)
    clean = smoke_free(masks, config.clean_margin_px)
    if not clean.any():
        raise ValueError(
            "fine_tune: no smoke-free pixels (the masks cover every frame): "
            "there is no clean background to build training blends from"
        )
    if not (masks > SMOKE_MASK_LEVEL).any() or config.iterations == 0:
        return []
    device = torch.device(device)
    sampler = _BlendSampler(frames, clean, coarse_opacity(frames, masks, A, config), A, config)
    model.to(device).train()
    optimiser = Adam(model.parameters(), lr=config.lr, weight_decay=config.weight_decay, decoupled=True)

    def schedule(step: int) -> float:
        if step < config.warmup:
            return (step + 1) / (config.warmup + 1)
        progress_ = (step - config.warmup) / max(config.iterations - config.warmup, 1)
        return 0.5 * (1.0 + math.cos(math.pi * progress_))

    losses = []
    with torch_threads(CPU_THREADS):
        for step in range(config.iterations):
            optimiser.lr_factor = schedule(step)
            hazy, target, weight = sampler.batch(config.batch)
            prediction = _run(model, _to_net(hazy, device))
            w = torch.from_numpy(np.ascontiguousarray(weight)).to(device)[:, None]
            error = (prediction - _to_net(target, device)).abs() * w
            loss = error.sum() / (3.0 * w.sum()).clamp_min(LOSS_WEIGHT_FLOOR)
            optimiser.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), config.grad_clip)
            optimiser.step()
            losses.append(float(loss.detach()))
            if progress is not None:
                progress(1)
    model.eval()
    return losses


def recover_background(
    model: nn.Module,
    frames: np.ndarray,
    masks: np.ndarray,
    config: DehazeConfig = DehazeConfig(),
    device: str | torch.device = "cpu",
    progress: Callable[[int], object] | None = None,
    workers: int = 1,
) -> np.ndarray:
    """Clean background ``(T, H, W, 3)`` float32 in [0, 1] behind the smoke.

    The network output is blended in by the soft mask: ``m * net(I) + (1 - m) * I``, so
    outside the masks the result is the input frame itself; frames without smoke are not run.
    ``progress(n)`` is called with the frames done (the skipped ones first), T in all. Torch runs
    on :data:`CPU_THREADS` threads, whatever the caller's; on the CPU ``workers`` batches run at
    once (torch's kernels release the GIL): the same bits for any number of workers. On a GPU one at a time.
    """
    frames, masks = _check_video(frames, masks)
    device = torch.device(device)
    model.to(device).eval()
    out = frames.copy()
    todo = np.flatnonzero(masks.max(axis=(1, 2)) > 0.0)
    if progress is not None:
        progress(len(frames) - len(todo))
    batches = [todo[start : start + config.inference_batch] for start in range(0, len(todo), config.inference_batch)]

    def network(idx: np.ndarray) -> np.ndarray:
        with torch.no_grad():  # grad mode is per thread
            x = _to_net(frames[idx], device)
            y = _run(model, x)
            if config.flip_average:
                y = 0.5 * (y + _run(model, x.flip(3)).flip(3))
            return _from_net(y)

    side_by_side = max(1, workers) if device.type == "cpu" else 1
    with torch_threads(CPU_THREADS), ThreadPoolExecutor(side_by_side) as pool:
        for idx, net in zip(batches, pool.map(network, batches)):
            m = masks[idx][..., None]
            out[idx] = np.clip(m * net + (1.0 - m) * frames[idx], 0.0, 1.0)
            if progress is not None:
                progress(len(idx))
    return out


@dataclass
class RevealedBackground:
    """The network's background blended with what other frames reveal behind the smoke.

    ``background`` (T,H,W,3) the blend; ``revealed`` (T,H,W,3) and ``found`` (T,H,W) bool what
    the other frames show and where; ``summary`` how much was found, and how, in words.
    """

    background: np.ndarray
    revealed: np.ndarray
    found: np.ndarray
    summary: str


def blend_revealed(
    frames: np.ndarray,
    masks: np.ndarray,
    network_background: np.ndarray,
    config: DehazeConfig,
    geometry: DepthCameras | None,
    progress: Callable[[int], object] | None = None,
    workers: int = 1,
) -> RevealedBackground:
    """Replace or blend the network's background where other frames show it smoke-free.

    ``geometry``: the cameras' per-pixel depth (None: by optical flow alone). Found by depth, a
    pixel gets ``depth_reveal_weight``; found by flow, it is first re-registered to the frame's own
    texture (``reveal_align_px``) and gets ``reveal_weight``. ``workers``: :func:`~wildsmoke.clean.reveal.reveal_by_depth`'s.
    """
    hidden = reveal_hidden(
        frames, masks, config.clean_margin_px, config.reveal_window, geometry, progress=progress, workers=workers
    )
    revealed = hidden.revealed
    by_flow = hidden.found & ~hidden.by_depth
    if config.reveal_align_px > 0 and by_flow.any():
        aligned = align_to_frames(frames, revealed, by_flow, config.reveal_align_px)
        revealed = np.where(by_flow[..., None], aligned, revealed).astype(np.float32)
        del aligned  # a clip-sized array, not needed past here
    weight = config.reveal_weight  # one weight while no pixel was found by depth
    if hidden.by_depth.any():
        weight = np.where(hidden.by_depth, np.float32(config.depth_reveal_weight), np.float32(config.reveal_weight))
    blend = combine_backgrounds(frames, masks, network_background, revealed, hidden.found, weight)
    return RevealedBackground(blend, revealed, hidden.found, hidden.summary())


def preview_rows(frames: np.ndarray, network_background: np.ndarray, blended: RevealedBackground | None) -> list[np.ndarray]:
    """The dehaze preview's rows, at the frames a strip shows (``preview.pick_frames``): the frames, the network's
    background and, with a reveal, what it found (tinted), the blend."""
    shown = pick_frames(len(frames))  # picked first: the tint never copies the whole clip
    rows = [frames[shown], network_background[shown]]
    if blended is not None:
        rows += [overlay(blended.revealed[shown], blended.found[shown]), blended.background[shown]]
    return rows
