"""The learned view prior: a small U-Net that corrects the built-in generator's views (issue: a view prior of our
own). Pure torch; trained on :mod:`wildsmoke.views.prior_data` (plumes the project simulates and renders), never on
a scored scene.

Per view, the network sees ``INPUT_CHANNELS`` maps of S x S: the built-in view's radiance and opacity at the
offset (:func:`wildsmoke.views.lift.builtin`), the input frame's radiance and opacity, and three constant maps of
the conditioning (the azimuth offset / OFFSET_UNIT_DEG, the input camera's pitch / PITCH_UNIT_DEG, its focal factor
(focal / image width) - FOCAL_CENTRE). It returns the view as the built-in's plus a residual, clipped to [0, 1]:
its last layer starts at zero, so an untrained prior is the built-in generator. Each frame is corrected on its
own from that frame alone, so the prior adds no state that could flicker from frame to frame.

Mirror symmetry: an image flipped left-right is the mirrored world seen at the negated offset (the plumes' physics
and the top light are mirror-symmetric), which training uses as augmentation.
"""

from __future__ import annotations

import math
import pickle
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np
import torch
from torch import nn
from torch.nn import functional

from wildsmoke.core.optim import Adam
from wildsmoke.settings import check_settings, setting
from wildsmoke.views.schedule import Views

OFFSET_UNIT_DEG = 30.0  # conditioning scale: the views stage's widest default offset maps to +-1
PITCH_UNIT_DEG = 30.0  # the training cameras' pitch range (-10 to 35 deg) maps to about -0.3 .. 1.2
FOCAL_CENTRE = 1.3  # the middle of the training focal factors (0.9 to 1.8)
INPUT_CHANNELS = 7  # built-in view (radiance, opacity), input frame (radiance, opacity), offset, pitch, focal
OUTPUT_CHANNELS = 2  # the view's radiance and opacity
LEVELS = 3  # resolution levels of the U-Net: S, S/2, S/4, then a bottleneck at S/8
MIN_SIDE = 2**LEVELS  # images are padded to a multiple of this side (px)
TRAINING_IMAGES = ("base", "frame", "target")  # the image fields of a TrainingSet
CROP_SMOKE_ALPHA = 0.01  # a training crop is centred on a pixel whose target or built-in opacity exceeds this


@dataclass(frozen=True)
class PriorModelConfig:
    """The view prior's size and its training."""

    width: int = setting(16, "channels at full resolution; doubled at each coarser level", minimum=4, maximum=64)
    steps: int = setting(4000, "training steps (Adam)", minimum=1)
    batch: int = setting(16, "crops a step", minimum=1)
    crop: int = setting(64, "side of the square training crops", unit="px", minimum=MIN_SIDE)
    learning_rate: float = setting(2e-3, "Adam's step size at the start; cosine decay to zero", exclusive_minimum=0)
    held_out_plumes: int = setting(16, "the dataset's last plumes, kept out of training to measure the prior on", minimum=0)
    validate_every: int = setting(500, "steps between two scores on the held-out plumes", minimum=1)
    seed: int = setting(0, "seed of the initial weights and of the crops drawn", minimum=0)

    def __post_init__(self):
        check_settings(self)


def _block(inputs: int, outputs: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(inputs, outputs, 3, padding=1), nn.SiLU(), nn.Conv2d(outputs, outputs, 3, padding=1), nn.SiLU()
    )


class ViewPrior(nn.Module):
    """U-Net on (B, INPUT_CHANNELS, H, W), H and W multiples of MIN_SIDE -> residual (B, OUTPUT_CHANNELS, H, W)."""

    def __init__(self, width: int = 16):
        super().__init__()
        channels = [width * 2**level for level in range(LEVELS + 1)]
        self.down = nn.ModuleList([_block(INPUT_CHANNELS, channels[0])])
        self.down.extend(_block(channels[i], channels[i + 1]) for i in range(LEVELS))
        self.up = nn.ModuleList(_block(channels[i + 1] + channels[i], channels[i]) for i in reversed(range(LEVELS)))
        self.head = nn.Conv2d(channels[0], OUTPUT_CHANNELS, 1)
        nn.init.zeros_(self.head.weight)
        nn.init.zeros_(self.head.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        skips = []
        for i, block in enumerate(self.down):
            x = block(x if i == 0 else functional.avg_pool2d(x, 2))
            skips.append(x)
        for block, skip in zip(self.up, reversed(skips[:-1])):
            x = block(torch.cat([functional.interpolate(x, scale_factor=2.0, mode="bilinear"), skip], dim=1))
        return self.head(x)


def network_inputs(
    base_smoke: torch.Tensor,
    base_alpha: torch.Tensor,
    smoke: torch.Tensor,
    alpha: torch.Tensor,
    offset_deg: torch.Tensor,
    pitch_deg: torch.Tensor,
    focal_factor: torch.Tensor,
) -> torch.Tensor:
    """The network's input (B, INPUT_CHANNELS, H, W) from the built-in views and input frames (B,H,W) and the
    conditioning (B,): offset and pitch in deg, focal factor = focal / image width."""
    shape = base_smoke.shape
    condition = torch.stack([offset_deg / OFFSET_UNIT_DEG, pitch_deg / PITCH_UNIT_DEG, focal_factor - FOCAL_CENTRE], dim=1).to(
        base_smoke.dtype
    )
    maps = condition[:, :, None, None].expand(shape[0], 3, shape[1], shape[2])
    return torch.cat([torch.stack([base_smoke, base_alpha, smoke, alpha], dim=1), maps], dim=1)


def corrected(model: ViewPrior, inputs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(radiance, opacity) (B,H,W) in [0, 1]: the built-in view (inputs' first two channels) plus the network's
    residual. Inputs of any side are padded (replicated edges) to a multiple of MIN_SIDE and cropped back."""
    height, width = inputs.shape[-2:]
    pad_h, pad_w = -height % MIN_SIDE, -width % MIN_SIDE
    padded = functional.pad(inputs, (0, pad_w, 0, pad_h), mode="replicate") if pad_h or pad_w else inputs
    out = (padded[:, :OUTPUT_CHANNELS] + model(padded))[:, :, :height, :width].clamp(0.0, 1.0)
    return out[:, 0], out[:, 1]


def pitch_and_focal(c2w: np.ndarray, k: np.ndarray, width: int) -> tuple[np.ndarray, np.ndarray]:
    """(pitch deg, focal factor) (T,) of cameras c2w (T,4,4) OpenGL, y up, K (T,3,3) px, images ``width`` px wide:
    the pitch is positive for a camera looking down (as the training cameras are drawn)."""
    looking_up = np.clip(np.asarray(c2w)[:, 1, 2], -1.0, 1.0)  # the camera's +z axis points back, up for a look down
    return np.degrees(np.arcsin(looking_up)), np.asarray(k)[:, 0, 0] / float(width)


def apply_prior(
    model: ViewPrior,
    base_smoke: np.ndarray,
    base_alpha: np.ndarray,
    smoke: np.ndarray,
    alpha: np.ndarray,
    offsets: np.ndarray,
    pitch_deg: np.ndarray,
    focal_factor: np.ndarray,
    device: torch.device | str = "cpu",
    progress: Callable[[int], object] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Corrected views (radiance, opacity) (T,V,H,W) float32 of the built-in views ``base_*`` (T,V,H,W), from the
    input frames ``smoke``, ``alpha`` (T,H,W), offsets (V,) deg and each frame's pitch (T,) deg and focal factor (T,).
    One batch of V views a frame; ``progress(1)`` a frame."""
    frames, count = base_smoke.shape[:2]
    out_smoke, out_alpha = np.zeros_like(base_smoke, np.float32), np.zeros_like(base_alpha, np.float32)
    model = model.to(device).eval()
    offset = torch.as_tensor(np.asarray(offsets, np.float32), device=device)
    with torch.no_grad():
        for t in range(frames):
            inputs = network_inputs(
                torch.as_tensor(base_smoke[t], dtype=torch.float32, device=device),
                torch.as_tensor(base_alpha[t], dtype=torch.float32, device=device),
                torch.as_tensor(smoke[t], dtype=torch.float32, device=device).expand(count, -1, -1),
                torch.as_tensor(alpha[t], dtype=torch.float32, device=device).expand(count, -1, -1),
                offset,
                torch.full((count,), float(pitch_deg[t]), device=device),
                torch.full((count,), float(focal_factor[t]), device=device),
            )
            view_smoke, view_alpha = corrected(model, inputs)
            out_smoke[t], out_alpha[t] = view_smoke.cpu().numpy(), view_alpha.cpu().numpy()
            if progress is not None:
                progress(1)
    return out_smoke, out_alpha


def prior_views(
    model: ViewPrior,
    base: Views,
    smoke: np.ndarray,
    alpha: np.ndarray,
    c2w: np.ndarray,
    k: np.ndarray,
    device: torch.device | str = "cpu",
    progress: Callable[[int], object] | None = None,
) -> Views:
    """The built-in views ``base`` corrected by the prior: the same cameras and offsets. smoke, alpha (T,H,W) the
    input frames; c2w (T,4,4) their cameras (y up, as the views stage's orbit assumes), k (T,3,3) or (3,3) px."""
    frames, _, width = np.shape(smoke)
    k = np.broadcast_to(np.asarray(k, np.float64), (frames, 3, 3))
    pitch_deg, focal_factor = pitch_and_focal(c2w, k, width)
    images, alphas = apply_prior(
        model, base.images, base.alpha, smoke, alpha, base.offsets, pitch_deg, focal_factor, device, progress
    )
    return Views(images=images, alpha=alphas, c2w=base.c2w, offsets=base.offsets)


@dataclass(frozen=True)
class TrainingSet:
    """Views to learn, M = samples x offsets of them: ``base`` (M,2,S,S) the built-in view (radiance, opacity),
    ``frame`` (M,2,S,S) the input frame, ``target`` (M,2,S,S) the rendered truth, float16; ``offset_deg``,
    ``pitch_deg``, ``focal_factor`` (M,) float32; ``plume`` (M,) the plume each came from."""

    base: np.ndarray
    frame: np.ndarray
    target: np.ndarray
    offset_deg: np.ndarray
    pitch_deg: np.ndarray
    focal_factor: np.ndarray
    plume: np.ndarray

    def subset(self, keep: np.ndarray) -> TrainingSet:
        return TrainingSet(**{name: value[keep] for name, value in asdict(self).items()})


def training_set(samples, base_smoke: np.ndarray, base_alpha: np.ndarray) -> TrainingSet:
    """One row a (sample, offset) of :class:`~wildsmoke.views.prior_data.PriorSamples` and its built-in views
    (N,V,S,S)."""
    n, v = base_smoke.shape[:2]
    half = np.float16

    def per_view(values):
        return np.repeat(np.asarray(values), v, axis=0)

    def view_rows(smoke, alpha):  # (N,V,S,S) twice -> (N*V,2,S,S)
        return np.stack([smoke, alpha], axis=2).reshape(n * v, 2, *smoke.shape[2:]).astype(half)

    return TrainingSet(
        base=view_rows(base_smoke, base_alpha),
        frame=per_view(np.stack([samples.input_smoke[:, 1], samples.input_alpha[:, 1]], axis=1)).astype(half),
        target=view_rows(samples.view_smoke, samples.view_alpha),
        offset_deg=np.tile(np.asarray(samples.offsets, np.float32), n),
        pitch_deg=per_view(samples.pitch_deg).astype(np.float32),
        focal_factor=per_view(samples.focal_factor).astype(np.float32),
        plume=per_view(samples.plume),
    )


def _as_inputs(data: TrainingSet, rows: np.ndarray, flip: np.ndarray | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """(network inputs (B,INPUT_CHANNELS,S,S), targets (B,2,S,S)) of ``rows``; ``flip`` (B,) bool mirrors those rows
    left-right and negates their offsets."""
    base, frame, target = (torch.as_tensor(getattr(data, name)[rows], dtype=torch.float32) for name in TRAINING_IMAGES)
    offset = torch.as_tensor(data.offset_deg[rows])
    if flip is not None and flip.any():
        mirrored = torch.as_tensor(flip)
        base[mirrored], frame[mirrored], target[mirrored] = (x[mirrored].flip(-1) for x in (base, frame, target))
        offset = torch.where(mirrored, -offset, offset)
    inputs = network_inputs(
        base[:, 0],
        base[:, 1],
        frame[:, 0],
        frame[:, 1],
        offset,
        torch.as_tensor(data.pitch_deg[rows]),
        torch.as_tensor(data.focal_factor[rows]),
    )
    return inputs, target


def _crops(data: TrainingSet, rows: np.ndarray, side: int, rng: np.random.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """Training crops (B,INPUT_CHANNELS,side,side), (B,2,side,side) of ``rows``, each centred (as far as the image
    allows) on a random pixel with smoke in the target or the built-in view, half of them mirrored."""
    inputs, target = _as_inputs(data, rows, rng.random(len(rows)) < 0.5)
    size = inputs.shape[-1]
    if side >= size:
        return inputs, target
    out_inputs, out_target = [], []
    for i in range(len(rows)):
        smoky = np.flatnonzero(((target[i, 1] > CROP_SMOKE_ALPHA) | (inputs[i, 1] > CROP_SMOKE_ALPHA)).numpy().ravel())
        centre = int(rng.choice(smoky)) if smoky.size else int(rng.integers(size * size))
        top = int(np.clip(centre // size - side // 2, 0, size - side))
        left = int(np.clip(centre % size - side // 2, 0, size - side))
        out_inputs.append(inputs[i, :, top : top + side, left : left + side])
        out_target.append(target[i, :, top : top + side, left : left + side])
    return torch.stack(out_inputs), torch.stack(out_target)


def mean_squared_errors(model: ViewPrior, data: TrainingSet, batch: int = 32) -> dict[float, tuple[float, float, float, float]]:
    """Per offset: (prior radiance MSE, prior opacity MSE, built-in radiance MSE, built-in opacity MSE) over the
    whole images of ``data``."""
    sums: dict[float, np.ndarray] = {}
    counts: dict[float, int] = {}
    model.eval()
    with torch.no_grad():
        for first in range(0, len(data.plume), batch):
            rows = np.arange(first, min(first + batch, len(data.plume)))
            inputs, target = _as_inputs(data, rows)
            smoke, alpha = corrected(model, inputs)
            errors = torch.stack(
                [
                    ((smoke - target[:, 0]) ** 2).mean((1, 2)),
                    ((alpha - target[:, 1]) ** 2).mean((1, 2)),
                    ((inputs[:, 0] - target[:, 0]) ** 2).mean((1, 2)),
                    ((inputs[:, 1] - target[:, 1]) ** 2).mean((1, 2)),
                ],
                dim=1,
            ).numpy()
            for row, offset in enumerate(data.offset_deg[rows]):
                sums[float(offset)] = sums.get(float(offset), 0.0) + errors[row]
                counts[float(offset)] = counts.get(float(offset), 0) + 1
    return {offset: tuple(float(x) for x in sums[offset] / counts[offset]) for offset in sorted(sums)}


def held_out_rows(plume: np.ndarray, count: int) -> np.ndarray:
    """(M,) bool: the rows of the last ``count`` plumes of ``plume`` (M,), at most all but one of them."""
    plumes = np.unique(plume)
    return np.isin(plume, plumes[len(plumes) - min(count, len(plumes) - 1) :] if count else plumes[:0])


def train_prior(
    data: TrainingSet,
    config: PriorModelConfig,
    progress: Callable[[int], object] | None = None,
    log: Callable[[str], object] | None = None,
) -> tuple[ViewPrior, dict[str, np.ndarray], dict[float, tuple[float, float, float, float]]]:
    """Train a :class:`ViewPrior` on the plumes of ``data`` except its last ``held_out_plumes``; mean squared error of
    radiance and opacity on crops. Returns (model, curves): ``loss`` (steps,), ``validation_step`` (K,) and
    ``validation_mse`` (K,2) (radiance, opacity, all offsets) on the held-out plumes, where there are any; and the
    last validation's :func:`mean_squared_errors` per offset (empty without held-out plumes).
    ``progress(1)`` a step; ``log(line)`` at each validation."""
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    held = held_out_rows(data.plume, config.held_out_plumes)
    train, validation = data.subset(~held), data.subset(held)
    model = ViewPrior(config.width)
    optimiser = Adam(model.parameters(), lr=config.learning_rate)
    losses, validation_step, validation_mse, held_out = np.zeros(config.steps, np.float32), [], [], {}
    for step in range(config.steps):
        optimiser.lr_factor = 0.5 * (1.0 + math.cos(math.pi * step / config.steps))
        model.train()
        inputs, target = _crops(data=train, rows=rng.integers(len(train.plume), size=config.batch), side=config.crop, rng=rng)
        smoke, alpha = corrected(model, inputs)
        loss = functional.mse_loss(smoke, target[:, 0]) + functional.mse_loss(alpha, target[:, 1])
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        losses[step] = float(loss.detach())
        if progress is not None:
            progress(1)
        if len(validation.plume) and ((step + 1) % config.validate_every == 0 or step + 1 == config.steps):
            held_out = mean_squared_errors(model, validation)
            scores = np.array(list(held_out.values()))
            validation_step.append(step + 1)
            validation_mse.append(scores[:, :2].mean(0))
            if log is not None:
                log(f"step {step + 1}: held-out radiance MSE {scores[:, 0].mean():.3g} (built-in {scores[:, 2].mean():.3g})")
    curves = {
        "loss": losses,
        "validation_step": np.asarray(validation_step, np.int64),
        "validation_mse": np.asarray(validation_mse, np.float32).reshape(-1, 2),
    }
    return model, curves, held_out


def save_prior(path, model: ViewPrior, config: PriorModelConfig, provenance: dict) -> None:
    """Write the weights with their settings and provenance (a torch file of tensors, numbers and strings)."""
    torch.save({"state": model.state_dict(), "config": asdict(config), "provenance": provenance}, path)


def load_prior(path) -> tuple[ViewPrior, dict]:
    """(model, the file's provenance) from :func:`save_prior`'s file; a clear error names the file otherwise."""
    try:
        stored = torch.load(path, map_location="cpu", weights_only=True)
        model = ViewPrior(int(stored["config"]["width"]))
        model.load_state_dict(stored["state"])
    except (OSError, RuntimeError, KeyError, TypeError, ValueError, pickle.UnpicklingError) as error:
        raise ValueError(f"{path}: not a view prior written by wildsmoke (save_prior): {error}") from error
    return model, stored["provenance"]
