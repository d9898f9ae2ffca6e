"""DehazeFormer-T laid out as the official code (parameter names match its checkpoints), and their loading.

Works in the official [-1, 1] range (``2 I - 1``); inputs are padded by reflection to a
multiple of ``PAD_MULTIPLE``. ``load_official_weights`` takes the released ``{'state_dict': ...}``
(``module.`` prefixes and all) and names what does not fit.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import torch
import torch.nn.functional as F
from torch import nn

# Revised LayerNorm variance floor inside its sqrt (the official RLN's eps).
RLN_EPS = 1e-5

# Total down-sampling (two stride-2 patch merges) times the attention window: padding every
# input to this multiple keeps all windows whole and all reflect pads smaller than the map.
PAD_MULTIPLE = 32

# State-dict prefix that torch.nn.DataParallel adds to every key of the official checkpoints.
DATAPARALLEL_PREFIX = "module."

CHECKPOINT_SHOWN = 5  # keys listed in a checkpoint error (one line: DehazeFormer-T has hundreds)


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

    def __init__(self, network_depth: int, dim: int, num_heads: int, mlp_ratio: float, window: int, shift: int, use_attn: bool):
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

    def __init__(
        self, network_depth: int, dim: int, depth: int, num_heads: int, mlp_ratio: float, window: int, attn_ratio: float
    ):
        super().__init__()
        first_attn = depth - attn_ratio * depth
        self.blocks = nn.ModuleList(
            TransformerBlock(network_depth, dim, num_heads, mlp_ratio, window, 0 if i % 2 == 0 else window // 2, i >= first_attn)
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
        self.proj = nn.Conv2d(in_chans, embed_dim, k, stride=stride, padding=(k - stride + 1) // 2, padding_mode="reflect")

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.proj(x)


class PatchUnEmbed(nn.Module):
    """Conv to ``out * factor^2`` channels, then pixel shuffle: up-sampling by ``factor``."""

    def __init__(self, factor: int, out_chans: int, embed_dim: int, kernel_size: int = 1):
        super().__init__()
        self.proj = nn.Sequential(
            nn.Conv2d(embed_dim, out_chans * factor**2, kernel_size, padding=kernel_size // 2, padding_mode="reflect"),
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
        self.mlp = nn.Sequential(nn.Conv2d(dim, hidden, 1, bias=False), nn.ReLU(), nn.Conv2d(hidden, dim * height, 1, bias=False))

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

    def __init__(
        self,
        embed_dims=(24, 48, 96, 48, 24),
        mlp_ratios=(2.0, 4.0, 4.0, 2.0, 2.0),
        depths=(4, 4, 4, 2, 2),
        num_heads=(2, 4, 6, 1, 1),
        attn_ratio=(0.0, 0.5, 1.0, 0.0, 0.0),
        window_size: int = 8,
        in_chans: int = 3,
        out_chans: int = 4,
    ):
        super().__init__()
        if embed_dims[1] != embed_dims[3] or embed_dims[0] != embed_dims[4]:
            raise ValueError(f"skip connections need embed_dims[1] == [3] and [0] == [4], got {embed_dims}")
        self.patch_size = 4
        total = sum(depths)

        def layer(i: int) -> BasicLayer:
            return BasicLayer(total, embed_dims[i], depths[i], num_heads[i], mlp_ratios[i], window_size, attn_ratio[i])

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
        x = pad_reflect(x, self.patch_size)
        k, b = torch.split(self.forward_features(x), (1, 3), dim=1)
        return (k * x - b + x)[:, :, :h, :w]


def dehazeformer_t(seed: int = 0) -> DehazeFormer:
    """DehazeFormer-T, the layout of the official ``dehazeformer_t()`` checkpoints.

    Initialised from ``seed`` without touching the global torch random state.
    """
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return DehazeFormer(
            embed_dims=(24, 48, 96, 48, 24),
            mlp_ratios=(2.0, 4.0, 4.0, 2.0, 2.0),
            depths=(4, 4, 4, 2, 2),
            num_heads=(2, 4, 6, 1, 1),
            attn_ratio=(0.0, 0.5, 1.0, 0.0, 0.0),
            window_size=8,
        )


def pad_reflect(x: torch.Tensor, multiple: int) -> torch.Tensor:
    """Pad ``(B, C, H, W)`` at the bottom/right to multiples of ``multiple``.

    Reflect padding where the map is large enough, else edge replication (reflect needs pad < size).
    """
    h, w = x.shape[2:]
    pad_h, pad_w = (-h) % multiple, (-w) % multiple
    if pad_h == 0 and pad_w == 0:
        return x
    mode = "reflect" if pad_h < h and pad_w < w else "replicate"
    return F.pad(x, (0, pad_w, 0, pad_h), mode=mode)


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
            raise ValueError(
                f"checkpoint entry {key!r} is a {type(value).__name__}, not a tensor: expected "
                "{'state_dict': {name: tensor}} (the official release) or a bare state dict"
            )
        out[key[len(DATAPARALLEL_PREFIX) :] if key.startswith(DATAPARALLEL_PREFIX) else key] = value
    return out


def _listed(items: list[str], what: str) -> str:
    """``'N what: a, b, c and M more'`` (at most ``CHECKPOINT_SHOWN`` items)."""
    shown = "; ".join(items[:CHECKPOINT_SHOWN]) + (
        f" and {len(items) - CHECKPOINT_SHOWN} more" if len(items) > CHECKPOINT_SHOWN else ""
    )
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
    mismatched = [
        f"{k}: checkpoint {tuple(state[k].shape)}, expected {tuple(own[k].shape)}"
        for k in sorted(set(own) & set(state))
        if state[k].shape != own[k].shape
    ]
    mismatched += [
        f"{k}: checkpoint {state[k].dtype}, expected a floating-point tensor like the model's {own[k].dtype}"
        for k in sorted(set(own) & set(state))
        if own[k].is_floating_point() and not state[k].is_floating_point()
    ]
    if missing or unexpected or mismatched:
        parts = [_listed(mismatched, "shape/dtype mismatches")] if mismatched else []
        parts += [_listed(missing, "missing keys")] if missing else []
        parts += [_listed(unexpected, "unexpected keys")] if unexpected else []
        raise ValueError(f"checkpoint does not fit DehazeFormer-T ({len(own)} tensors): " + "; ".join(parts))
    bad = [
        f"{k} ({int((~torch.isfinite(v)).sum())} of {v.numel()} values)"
        for k, v in state.items()
        if v.is_floating_point() and not bool(torch.isfinite(v).all())
    ]
    if bad:
        raise ValueError(f"checkpoint {_listed(bad, 'tensors hold NaN or inf')}: expected finite weights")
    model.load_state_dict(state, strict=True)
