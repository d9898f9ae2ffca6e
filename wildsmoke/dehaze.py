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
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import cv2
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from wildsmoke.imaging import SMOKE_MASK_LEVEL
from wildsmoke.reveal import REVEAL_METHODS, smoke_free

# --- named constants (thresholds and guards) -------------------------------------------
# Synthetic-blend crops are placed on a pixel where the coarse smoke is above this share of its maximum.
CROP_SMOKE_FRACTION = 0.5
# Revised LayerNorm variance floor inside its sqrt (the official RLN's eps).
RLN_EPS = 1e-5
# Total down-sampling (two stride-2 patch merges) times the attention window: padding every
# input to this multiple keeps all windows whole and all reflect pads smaller than the map.
PAD_MULTIPLE = 32
# State-dict prefix that torch.nn.DataParallel adds to every key of the official checkpoints.
DATAPARALLEL_PREFIX = "module."
CHECKPOINT_SHOWN = 5  # keys listed in a checkpoint error (one line: DehazeFormer-T has hundreds)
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
    dark_patch: int = 5  # px, odd, 1..63: min-filter size of the dark channel
    dark_top_fraction: float = 0.001  # fraction of in-mask pixels, 1e-5..0.1: brightest dark-channel pixels averaged into A
    # coarse smoke opacity S~ for the synthetic blends
    dcp_omega: float = 0.95  # 0..1: He's haze-keeping factor, S~ = omega * dark(I / A) inside the masks
    coarse_blur_px: float = 1.5  # px, 0..16: Gaussian sigma that smooths S~ (the prior's patch blockiness)
    opacity_gain_min: float = 0.6  # 0..4: lowest random gain on a pasted S~
    opacity_gain_max: float = 1.4  # 0..4: highest random gain on a pasted S~
    max_opacity: float = 0.95  # 0..0.99: S~ is clipped here (the background must stay visible)
    scale_min: float = 0.8  # 0.25..4: lowest random zoom of a pasted S~
    scale_max: float = 1.25  # 0.25..4: highest random zoom of a pasted S~
    smoke_shading: float = 0.1  # 0..0.5: relative amplitude of smooth smoke-colour variation (self-shadowing)
    clean_margin_px: int = 3  # px, 0..32: masks grow by this before their complement counts as smoke-free
    smokes_per_crop: int = 2  # 1..8: coarse-opacity crops composited (over each other) per training crop
    min_clean_fraction: float = 0.25  # 0..1: a training crop needs at least this share of smoke-free pixels
    # fine-tuning
    iterations: int = 300  # optimiser steps, 0..100000
    batch: int = 4  # crops per step, 1..256
    crop: int = 64  # px, 8..1024: training crop side (smaller frames use the whole frame)
    lr: float = 4e-3  # AdamW peak learning rate, 1e-6..1e-1
    weight_decay: float = 0.01  # AdamW decoupled weight decay, 0..1
    grad_clip: float = 1.0  # 1e-3..1e3: gradient norm clip (guards the high learning rate)
    warmup: int = 20  # steps of linear learning-rate warm-up, 0..10000 (cosine decay after)
    seed: int = 0  # 0..2**31-1: seeds the crop/smoke sampling
    # recovery
    inference_batch: int = 4  # frames per forward pass, 1..256
    flip_average: bool = True  # average the network on the frame and its mirror image (2x inference cost)
    # the background revealed by motion in other frames (wildsmoke/reveal.py)
    reveal_window: int = 32  # frames, 0..10000: how far each way to look for it (0 = network only)
    # px, 0..16: largest shift that re-registers it to each frame's own texture (0 = off). On
    # toy / dev_light (at reveal_weight 0.8) it lifts the background in the smoke from 23.0 / 22.6
    # to 23.7 / 23.4 dB, opacity after extraction from 26.6 / 25.1 to 27.2 / 25.7 dB
    # (bench/measure_extraction.py, with reveal_weight moved from 0.7 to 0.8 in the same change).
    reveal_align_px: float = 3.0
    # 0..1: its share in the blend with the network's background. The network's smoke residue
    # biases S, the revealed background's misalignment is noise that the extraction's window
    # averages out; aligned, 0.8 gives the best background on toy and dev_light and, within
    # 0.1 dB of 0.85, the best opacity (0.5 / 0.7 / 0.8 / 1.0: opacity 21.8 / 24.8 / 25.7 / 24.0
    # dB on dev_light).
    reveal_weight: float = 0.8
    # "depth": where the cameras carry a per-pixel depth (DUSt3R), the background is found by it
    # (reveal.reveal_by_depth: no flow, no drift, no alignment needed); else, and with "flow",
    # by the chained flow above.
    reveal_method: str = "depth"
    # 0..1: the depth-revealed background's share in the blend with the network's. It is not
    # misaligned, so the network adds only its smoke residue: 1.0 gives the best smoke and opacity
    # on toy and dev_light (0.8 / 1.0: smoke 29.5 / 31.0, opacity 24.9 / 26.6 dB on dev_light,
    # the smoke's grey fitted to each).
    depth_reveal_weight: float = 1.0

    def __post_init__(self):
        for name, (low, high) in CONFIG_RANGES.items():
            value = getattr(self, name)
            if not low <= value <= high:
                raise ValueError(f"DehazeConfig.{name} = {value} is outside [{low}, {high}]")
        if self.reveal_method not in REVEAL_METHODS:
            raise ValueError(f"DehazeConfig.reveal_method = {self.reveal_method!r}: expected one of {REVEAL_METHODS}")
        if self.dark_patch % 2 == 0:
            raise ValueError(f"DehazeConfig.dark_patch must be odd, got {self.dark_patch}")
        for low, high in (("opacity_gain_min", "opacity_gain_max"), ("scale_min", "scale_max")):
            if getattr(self, low) > getattr(self, high):
                raise ValueError(f"DehazeConfig.{low} must not exceed {high}")


# Inclusive ranges of the numeric DehazeConfig fields (the JSON schema mirrors them).
CONFIG_RANGES = {
    "dark_patch": (1, 63), "dark_top_fraction": (1e-5, 0.1), "dcp_omega": (0.0, 1.0),
    "coarse_blur_px": (0.0, 16.0), "opacity_gain_min": (0.0, 4.0), "opacity_gain_max": (0.0, 4.0),
    "max_opacity": (0.0, 0.99), "scale_min": (0.25, 4.0), "scale_max": (0.25, 4.0),
    "smoke_shading": (0.0, 0.5), "clean_margin_px": (0, 32), "smokes_per_crop": (1, 8),
    "min_clean_fraction": (0.0, 1.0), "iterations": (0, 100_000), "batch": (1, 256), "crop": (8, 1024),
    "lr": (1e-6, 0.1), "weight_decay": (0.0, 1.0), "grad_clip": (1e-3, 1e3), "warmup": (0, 10_000),
    "seed": (0, 2**31 - 1), "inference_batch": (1, 256), "reveal_window": (0, 10_000),
    "reveal_align_px": (0.0, 16.0), "reveal_weight": (0.0, 1.0), "depth_reveal_weight": (0.0, 1.0),
}


# --- the network (official DehazeFormer layout; parameter names match its checkpoints) ------
class RLN(nn.Module):
    """Revised LayerNorm: normalise over (C, H, W); also return the affine that undoes it.

    ``x (B, C, H, W)`` -> ``(normalised, rescale (B, C, 1, 1), rebias (B, C, 1, 1))``.
    """

    def __init__(self, dim: int):
        super().__init__()
        self.weight = nn.Parameter(torch.ones(1, dim, 1, 1))
        self.bias = nn.Parameter(torch.zeros(1, dim, 1, 1))
        self.meta1 = nn.Conv2d(1, dim, 1)
        self.meta2 = nn.Conv2d(1, dim, 1)
        nn.init.trunc_normal_(self.meta1.weight, std=0.02)
        nn.init.constant_(self.meta1.bias, 1.0)
        nn.init.trunc_normal_(self.meta2.weight, std=0.02)
        nn.init.constant_(self.meta2.bias, 0.0)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        mean = x.mean(dim=(1, 2, 3), keepdim=True)
        std = torch.sqrt((x - mean).pow(2).mean(dim=(1, 2, 3), keepdim=True) + RLN_EPS)
        normalised = (x - mean) / std  # std >= sqrt(RLN_EPS) > 0
        return normalised * self.weight + self.bias, self.meta1(std), self.meta2(mean)


def _scaled_trunc_normal(conv: nn.Conv2d, gain: float) -> None:
    """Xavier-like truncated normal init ``std = gain sqrt(2 / (fan_in + fan_out))``, bias 0."""
    fan_in = conv.weight.shape[1] * conv.weight[0, 0].numel()
    fan_out = conv.weight.shape[0] * conv.weight[0, 0].numel()
    nn.init.trunc_normal_(conv.weight, std=gain * math.sqrt(2.0 / float(fan_in + fan_out)))
    if conv.bias is not None:
        nn.init.zeros_(conv.bias)


class Mlp(nn.Module):
    """Pointwise MLP ``dim -> hidden -> dim`` (1x1 convs, ReLU)."""

    def __init__(self, network_depth: int, dim: int, hidden: int):
        super().__init__()
        self.mlp = nn.Sequential(nn.Conv2d(dim, hidden, 1), nn.ReLU(True), nn.Conv2d(hidden, dim, 1))
        gain = (8 * network_depth) ** -0.25
        for layer in self.mlp:
            if isinstance(layer, nn.Conv2d):
                _scaled_trunc_normal(layer, gain)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.mlp(x)


def relative_position_features(window: int) -> torch.Tensor:
    """Log-spaced relative offsets ``sign(d) log(1 + |d|)`` of window cells, ``(N, N, 2)``, N = window^2."""
    ys, xs = torch.meshgrid(torch.arange(window), torch.arange(window), indexing="ij")
    cells = torch.stack([ys.flatten(), xs.flatten()])  # (2, N)
    offsets = (cells[:, :, None] - cells[:, None, :]).permute(1, 2, 0).float()
    return torch.sign(offsets) * torch.log1p(offsets.abs())


class WindowAttention(nn.Module):
    """Multi-head self-attention inside windows with an MLP relative-position bias.

    ``qkv (B*, N, 3C)`` (Q, K, V concatenated along channels) -> ``(B*, N, C)``.
    """

    def __init__(self, dim: int, window: int, num_heads: int):
        super().__init__()
        self.dim = dim
        self.num_heads = num_heads
        self.register_buffer("relative_positions", relative_position_features(window))
        self.meta = nn.Sequential(nn.Linear(2, 256), nn.ReLU(True), nn.Linear(256, num_heads))

    def forward(self, qkv: torch.Tensor) -> torch.Tensor:
        b, n, _ = qkv.shape
        q, k, v = qkv.reshape(b, n, 3, self.num_heads, self.dim // self.num_heads).permute(2, 0, 3, 1, 4)
        bias = self.meta(self.relative_positions).permute(2, 0, 1).unsqueeze(0)  # (1, heads, N, N)
        out = F.scaled_dot_product_attention(q, k, v, attn_mask=bias)  # scale 1/sqrt(head_dim)
        return out.transpose(1, 2).reshape(b, n, self.dim)


class Attention(nn.Module):
    """Spatial mixing of a block: depthwise 5x5 conv on V, plus windowed attention if enabled.

    Shifted windows are made by reflect padding (not a cyclic roll), as in DehazeFormer.
    """

    def __init__(self, network_depth: int, dim: int, num_heads: int, window: int, shift: int, use_attn: bool):
        super().__init__()
        self.dim = dim
        self.window = window
        self.shift = shift
        self.use_attn = use_attn
        self.conv = nn.Conv2d(dim, dim, 5, padding=2, groups=dim, padding_mode="reflect")
        self.V = nn.Conv2d(dim, dim, 1)
        self.proj = nn.Conv2d(dim, dim, 1)
        if use_attn:
            self.QK = nn.Conv2d(dim, 2 * dim, 1)
            self.attn = WindowAttention(dim, window, num_heads)
        gain = (8 * network_depth) ** -0.25
        for conv in (self.conv, self.V, self.proj):
            _scaled_trunc_normal(conv, gain)
        if use_attn:
            _scaled_trunc_normal(self.QK, 1.0)

    def _windows(self, x: torch.Tensor) -> tuple[torch.Tensor, int, int]:
        """Pad ``(B, C, H, W)`` (shifted if ``shift``) and cut ``(B * nW, window^2, C)`` windows."""
        _, _, h, w = x.shape
        ws, s = self.window, self.shift
        pad_h, pad_w = (ws - h % ws) % ws, (ws - w % ws) % ws
        if s > 0:
            x = F.pad(x, (s, (ws - s + pad_w) % ws, s, (ws - s + pad_h) % ws), mode="reflect")
        else:
            x = F.pad(x, (0, pad_w, 0, pad_h), mode="reflect")
        b, c, hp, wp = x.shape
        x = x.permute(0, 2, 3, 1).reshape(b, hp // ws, ws, wp // ws, ws, c)
        return x.permute(0, 1, 3, 2, 4, 5).reshape(-1, ws * ws, c), hp, wp

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, _, h, w = x.shape
        v = self.V(x)
        mixed = self.conv(v)
        if self.use_attn:
            windows, hp, wp = self._windows(torch.cat([self.QK(x), v], dim=1))
            ws = self.window
            out = self.attn(windows).reshape(b, hp // ws, wp // ws, ws, ws, self.dim)
            out = out.permute(0, 1, 3, 2, 4, 5).reshape(b, hp, wp, self.dim)
            out = out[:, self.shift : self.shift + h, self.shift : self.shift + w, :]
            mixed = mixed + out.permute(0, 3, 1, 2)
        return self.proj(mixed)


class TransformerBlock(nn.Module):
    """Pre-norm (RLN, only with attention) spatial mixing + MLP, both residual."""

    def __init__(self, network_depth: int, dim: int, num_heads: int, mlp_ratio: float,
                 window: int, shift: int, use_attn: bool):
        super().__init__()
        self.use_attn = use_attn
        self.norm1 = RLN(dim) if use_attn else nn.Identity()
        self.attn = Attention(network_depth, dim, num_heads, window, shift, use_attn)
        self.mlp = Mlp(network_depth, dim, int(dim * mlp_ratio))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.use_attn:
            normalised, rescale, rebias = self.norm1(x)
            x = x + self.attn(normalised) * rescale + rebias
        else:
            x = x + self.attn(x)
        return x + self.mlp(x)


class BasicLayer(nn.Module):
    """``depth`` blocks; the last ``attn_ratio * depth`` use attention; odd blocks shift by window/2."""

    def __init__(self, network_depth: int, dim: int, depth: int, num_heads: int, mlp_ratio: float,
                 window: int, attn_ratio: float):
        super().__init__()
        first_attn = depth - attn_ratio * depth
        self.blocks = nn.ModuleList(
            TransformerBlock(network_depth, dim, num_heads, mlp_ratio, window,
                             0 if i % 2 == 0 else window // 2, i >= first_attn)
            for i in range(depth)
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for block in self.blocks:
            x = block(x)
        return x


class PatchEmbed(nn.Module):
    """Strided conv ``in -> out`` channels, down-sampling by ``stride`` (reflect padding)."""

    def __init__(self, stride: int, in_chans: int, embed_dim: int, kernel_size: int | None = None):
        super().__init__()
        k = stride if kernel_size is None else kernel_size
        self.proj = nn.Conv2d(in_chans, embed_dim, k, stride=stride, padding=(k - stride + 1) // 2,
                              padding_mode="reflect")

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.proj(x)


class PatchUnEmbed(nn.Module):
    """Conv to ``out * factor^2`` channels, then pixel shuffle: up-sampling by ``factor``."""

    def __init__(self, factor: int, out_chans: int, embed_dim: int, kernel_size: int = 1):
        super().__init__()
        self.proj = nn.Sequential(
            nn.Conv2d(embed_dim, out_chans * factor**2, kernel_size, padding=kernel_size // 2,
                      padding_mode="reflect"),
            nn.PixelShuffle(factor),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.proj(x)


class SKFusion(nn.Module):
    """Selective-kernel fusion of two ``(B, C, H, W)`` maps with channel weights (softmax over the two)."""

    def __init__(self, dim: int, height: int = 2, reduction: int = 8):
        super().__init__()
        self.height = height
        hidden = max(dim // reduction, 4)
        self.mlp = nn.Sequential(nn.Conv2d(dim, hidden, 1, bias=False), nn.ReLU(),
                                 nn.Conv2d(hidden, dim * height, 1, bias=False))

    def forward(self, feats: list[torch.Tensor]) -> torch.Tensor:
        b, c, h, w = feats[0].shape
        stacked = torch.cat(feats, dim=1).reshape(b, self.height, c, h, w)
        weights = self.mlp(stacked.sum(dim=1).mean(dim=(2, 3), keepdim=True))
        weights = torch.softmax(weights.reshape(b, self.height, c, 1, 1), dim=1)
        return (stacked * weights).sum(dim=1)


class DehazeFormer(nn.Module):
    """DehazeFormer (Song et al. 2023): a 5-stage U-shaped transformer, output ``K x - B + x``.

    ``x (B, 3, H, W)`` hazy image in [-1, 1] -> ``(B, 3, H, W)`` dehazed, same range.
    ``K (B, 1, H, W)`` and ``B (B, 3, H, W)`` are the network's features; the exact inversion
    of ``I = J (1 - S) + A S`` is ``K = S / (1 - S)``, ``B = K (2A - 1)``.
    """

    def __init__(self, embed_dims=(24, 48, 96, 48, 24), mlp_ratios=(2.0, 4.0, 4.0, 2.0, 2.0),
                 depths=(4, 4, 4, 2, 2), num_heads=(2, 4, 6, 1, 1), attn_ratio=(0.0, 0.5, 1.0, 0.0, 0.0),
                 window_size: int = 8, in_chans: int = 3, out_chans: int = 4):
        super().__init__()
        if embed_dims[1] != embed_dims[3] or embed_dims[0] != embed_dims[4]:
            raise ValueError(f"skip connections need embed_dims[1] == [3] and [0] == [4], got {embed_dims}")
        self.patch_size = 4
        total = sum(depths)

        def layer(i: int) -> BasicLayer:
            return BasicLayer(total, embed_dims[i], depths[i], num_heads[i], mlp_ratios[i], window_size,
                              attn_ratio[i])

        self.patch_embed = PatchEmbed(1, in_chans, embed_dims[0], kernel_size=3)
        self.layer1 = layer(0)
        self.patch_merge1 = PatchEmbed(2, embed_dims[0], embed_dims[1])
        self.skip1 = nn.Conv2d(embed_dims[0], embed_dims[0], 1)
        self.layer2 = layer(1)
        self.patch_merge2 = PatchEmbed(2, embed_dims[1], embed_dims[2])
        self.skip2 = nn.Conv2d(embed_dims[1], embed_dims[1], 1)
        self.layer3 = layer(2)
        self.patch_split1 = PatchUnEmbed(2, embed_dims[3], embed_dims[2])
        self.fusion1 = SKFusion(embed_dims[3])
        self.layer4 = layer(3)
        self.patch_split2 = PatchUnEmbed(2, embed_dims[4], embed_dims[3])
        self.fusion2 = SKFusion(embed_dims[4])
        self.layer5 = layer(4)
        self.patch_unembed = PatchUnEmbed(1, out_chans, embed_dims[4], kernel_size=3)
        # from scratch the network starts as the identity (K = B = 0), a safe dehazer for thin smoke
        nn.init.zeros_(self.patch_unembed.proj[0].weight)
        nn.init.zeros_(self.patch_unembed.proj[0].bias)

    def forward_features(self, x: torch.Tensor) -> torch.Tensor:
        """``(B, 3, H, W)`` with H, W multiples of 4 -> ``(B, 4, H, W)`` (K, then B)."""
        x = self.layer1(self.patch_embed(x))
        skip1 = x
        x = self.layer2(self.patch_merge1(x))
        skip2 = x
        x = self.patch_split1(self.layer3(self.patch_merge2(x)))
        x = self.fusion1([x, self.skip2(skip2)]) + x
        x = self.patch_split2(self.layer4(x))
        x = self.fusion2([x, self.skip1(skip1)]) + x
        return self.patch_unembed(self.layer5(x))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h, w = x.shape[2:]
        x = _pad_reflect(x, self.patch_size)
        k, b = torch.split(self.forward_features(x), (1, 3), dim=1)
        return (k * x - b + x)[:, :, :h, :w]


def dehazeformer_t(seed: int = 0) -> DehazeFormer:
    """DehazeFormer-T, the layout of the official ``dehazeformer_t()`` checkpoints.

    Initialised from ``seed`` without touching the global torch random state.
    """
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return DehazeFormer(embed_dims=(24, 48, 96, 48, 24), mlp_ratios=(2.0, 4.0, 4.0, 2.0, 2.0),
                            depths=(4, 4, 4, 2, 2), num_heads=(2, 4, 6, 1, 1),
                            attn_ratio=(0.0, 0.5, 1.0, 0.0, 0.0), window_size=8)


def _pad_reflect(x: torch.Tensor, multiple: int) -> torch.Tensor:
    """Pad ``(B, C, H, W)`` at the bottom/right to multiples of ``multiple``.

    Reflect padding where the map is large enough, else edge replication (reflect needs pad < size).
    """
    h, w = x.shape[2:]
    pad_h, pad_w = (-h) % multiple, (-w) % multiple
    if pad_h == 0 and pad_w == 0:
        return x
    mode = "reflect" if pad_h < h and pad_w < w else "replicate"
    return F.pad(x, (0, pad_w, 0, pad_h), mode=mode)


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
    return np.clip(frames, 0.0, 1.0), np.clip(masks, 0.0, 1.0)


def dark_channel(image: np.ndarray, patch: int) -> np.ndarray:
    """Dark channel ``min over a patch x patch window of min over RGB``: ``(H, W, 3)`` -> ``(H, W)``."""
    return cv2.erode(np.ascontiguousarray(image.min(axis=-1)), np.ones((patch, patch), np.uint8),
                     borderType=cv2.BORDER_REPLICATE)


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
    top = np.argpartition(values, values.size - count)[values.size - count:]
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


# --- checkpoints ----------------------------------------------------------------------------------
def adapt_official_state_dict(raw: Mapping) -> dict[str, torch.Tensor]:
    """Official checkpoint -> our state dict: unwrap ``{'state_dict': ...}``, strip ``module.``.

    ``raw``: what ``torch.load(path, map_location='cpu', weights_only=True)`` returns for an
    official ``.pth`` file, or a bare state dict (with or without the DataParallel prefix).
    """
    if not isinstance(raw, Mapping):
        raise ValueError(f"a checkpoint must be a mapping, got {type(raw).__name__}")
    state = raw["state_dict"] if "state_dict" in raw and isinstance(raw["state_dict"], Mapping) else raw
    out = {}
    for key, value in state.items():
        if not isinstance(value, torch.Tensor):
            raise ValueError(f"checkpoint entry {key!r} is a {type(value).__name__}, not a tensor: expected "
                             "{'state_dict': {name: tensor}} (the official release) or a bare state dict")
        out[key[len(DATAPARALLEL_PREFIX):] if key.startswith(DATAPARALLEL_PREFIX) else key] = value
    return out


def _listed(items: list[str], what: str) -> str:
    """``'N what: a, b, c and M more'`` (at most ``CHECKPOINT_SHOWN`` items)."""
    shown = "; ".join(items[:CHECKPOINT_SHOWN]) + (f" and {len(items) - CHECKPOINT_SHOWN} more" if len(items) > CHECKPOINT_SHOWN else "")
    return f"{len(items)} {what}: {shown}"


def load_official_weights(model: nn.Module, raw: Mapping) -> None:
    """Load an official DehazeFormer checkpoint into ``model`` with strict key and shape matching.

    Raises ValueError (one line) naming the missing keys, unexpected keys and shape or dtype
    mismatches (checkpoint's and model's), then any tensor holding NaN or inf. The model is
    untouched when it raises.
    """
    state = adapt_official_state_dict(raw)
    own = model.state_dict()
    missing = sorted(set(own) - set(state))
    unexpected = sorted(set(state) - set(own))
    mismatched = [f"{k}: checkpoint {tuple(state[k].shape)}, expected {tuple(own[k].shape)}"
                  for k in sorted(set(own) & set(state)) if state[k].shape != own[k].shape]
    mismatched += [f"{k}: checkpoint {state[k].dtype}, expected a floating-point tensor like the model's {own[k].dtype}"
                   for k in sorted(set(own) & set(state))
                   if own[k].is_floating_point() and not state[k].is_floating_point()]
    if missing or unexpected or mismatched:
        parts = [_listed(mismatched, "shape/dtype mismatches")] if mismatched else []
        parts += [_listed(missing, "missing keys")] if missing else []
        parts += [_listed(unexpected, "unexpected keys")] if unexpected else []
        raise ValueError(f"checkpoint does not fit DehazeFormer-T ({len(own)} tensors): " + "; ".join(parts))
    bad = [f"{k} ({int((~torch.isfinite(v)).sum())} of {v.numel()} values)" for k, v in state.items()
           if v.is_floating_point() and not bool(torch.isfinite(v).all())]
    if bad:
        raise ValueError(f"checkpoint {_listed(bad, 'tensors hold NaN or inf')}: expected finite weights")
    model.load_state_dict(state, strict=True)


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
    return model(_pad_reflect(x, PAD_MULTIPLE))[:, :, :h, :w]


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
            weight = self.clean[t, y:y + ch, x:x + cw]
            if weight.mean() >= self.cfg.min_clean_fraction:
                break
        return self.frames[t, y:y + ch, x:x + cw], weight.astype(np.float32)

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
        out[sy - y0:ey - y0, sx - x0:ex - x0] = s[sy:ey, sx:ex]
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


def fine_tune(model: nn.Module, frames: np.ndarray, masks: np.ndarray, A: np.ndarray,
              config: DehazeConfig = DehazeConfig(), device: str | torch.device = "cpu",
              progress: Callable[[int], object] | None = None) -> list[float]:
    """Fine-tune ``model`` in place on synthetic blends from this video; return the loss per step.

    ``frames (T, H, W, 3)``, ``masks (T, H, W)`` soft, ``A (3,)``. The loss is the L1 error
    (in the network's [-1, 1] units) over smoke-free pixels only. Raises ValueError when no
    pixel is smoke-free (full-frame masks); with empty masks there is no smoke to imitate, the
    model is left as it is and the curve is empty. ``progress(n)`` is called after each step.
    """
    frames, masks = _check_video(frames, masks)
    A = np.clip(np.asarray(A, np.float32).reshape(3), 0.0, 1.0)
    clean = smoke_free(masks, config.clean_margin_px)
    if not clean.any():
        raise ValueError("fine_tune: no smoke-free pixels (the masks cover every frame): "
                         "there is no clean background to build training blends from")
    if not (masks > SMOKE_MASK_LEVEL).any() or config.iterations == 0:
        return []
    device = torch.device(device)
    sampler = _BlendSampler(frames, clean, coarse_opacity(frames, masks, A, config), A, config)
    model.to(device).train()
    optimiser = torch.optim.AdamW(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)

    def schedule(step: int) -> float:
        if step < config.warmup:
            return (step + 1) / (config.warmup + 1)
        progress_ = (step - config.warmup) / max(config.iterations - config.warmup, 1)
        return 0.5 * (1.0 + math.cos(math.pi * progress_))

    scheduler = torch.optim.lr_scheduler.LambdaLR(optimiser, schedule)
    losses = []
    for _ in range(config.iterations):
        hazy, target, weight = sampler.batch(config.batch)
        prediction = _run(model, _to_net(hazy, device))
        w = torch.from_numpy(np.ascontiguousarray(weight)).to(device)[:, None]
        error = (prediction - _to_net(target, device)).abs() * w
        loss = error.sum() / (3.0 * w.sum()).clamp_min(LOSS_WEIGHT_FLOOR)
        optimiser.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), config.grad_clip)
        optimiser.step()
        scheduler.step()
        losses.append(float(loss.detach()))
        if progress is not None:
            progress(1)
    model.eval()
    return losses


def recover_background(model: nn.Module, frames: np.ndarray, masks: np.ndarray,
                       config: DehazeConfig = DehazeConfig(), device: str | torch.device = "cpu") -> np.ndarray:
    """Clean background ``(T, H, W, 3)`` float32 in [0, 1] behind the smoke.

    The network output is blended in by the soft mask: ``m * net(I) + (1 - m) * I``, so
    outside the masks the result is the input frame itself; frames without smoke are not run.
    """
    frames, masks = _check_video(frames, masks)
    device = torch.device(device)
    model.to(device).eval()
    out = frames.copy()
    todo = np.flatnonzero(masks.max(axis=(1, 2)) > 0.0)
    with torch.no_grad():
        for start in range(0, len(todo), config.inference_batch):
            idx = todo[start:start + config.inference_batch]
            x = _to_net(frames[idx], device)
            y = _run(model, x)
            if config.flip_average:
                y = 0.5 * (y + _run(model, x.flip(3)).flip(3))
            net = _from_net(y)
            m = masks[idx][..., None]
            out[idx] = np.clip(m * net + (1.0 - m) * frames[idx], 0.0, 1.0)
    return out
