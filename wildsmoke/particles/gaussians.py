"""Grey Gaussian particles and the per-frame fitting loop shared by the physical and visual stages.

A particle set is held as raw, unconstrained tensors (:class:`Gaussians`): positions (N,3) in
world units, log scales (N,3), quaternions (N,4) (w, x, y, z; normalised by the renderer),
opacity logits (N,) and grey-value logits (N,). :meth:`Gaussians.activated` maps them to what
:func:`wildsmoke.render.splat.tiles.render` takes. A frame's supervision (:class:`Targets`) is a stack of
C cameras with target images; :func:`fit` runs Adam on the weighted loss (photometric on
images, L1 on opacity, FFT on the marked images, plus any extra term the caller adds).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Callable

import numpy as np
import torch

from wildsmoke.core.geometry import scale_intrinsics
from wildsmoke.core.imaging import radiance_per_opacity, resize_stack, working_size
from wildsmoke.core.optim import Adam
from wildsmoke.particles.losses import fft_loss, inverse_sigmoid, photometric
from wildsmoke.render.splat.tiles import render
from wildsmoke.settings import check_settings, setting

# Scales are clamped into [SCALE_FLOOR, SCALE_CEIL] world units (camera distance is 1): below
# the floor a Gaussian is far under a pixel, above the ceiling it covers the whole view.
SCALE_FLOOR = 1e-4
SCALE_CEIL = 1.0
# Floor of the mean spacing used to size new particles (world units), for coincident points.
SPACING_FLOOR = 1e-3
# A quaternion shorter than this is treated as the identity rotation when exported.
QUAT_FLOOR = 1e-8
IDENTITY = torch.tensor([1.0, 0.0, 0.0, 0.0])


@dataclass
class Gaussians:
    """Raw parameters of N grey Gaussians (see the module docstring); every field is a tensor."""

    positions: torch.Tensor  # (N, 3) world units
    log_scales: torch.Tensor  # (N, 3) log of std-dev in world units
    quats: torch.Tensor  # (N, 4) w, x, y, z, any norm
    opacity_logits: torch.Tensor  # (N,)
    color_logits: torch.Tensor  # (N,)

    def activated(self) -> tuple[torch.Tensor, ...]:
        """(means, scales, quats, opacities, colors) for the renderer."""
        scales = torch.exp(self.log_scales).clamp(SCALE_FLOOR, SCALE_CEIL)
        return self.positions, scales, self.quats, torch.sigmoid(self.opacity_logits), torch.sigmoid(self.color_logits)

    def tensors(self) -> dict[str, torch.Tensor]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def detached(self) -> "Gaussians":
        """A copy that does not share storage or gradients with this one."""
        return Gaussians(**{k: v.detach().clone() for k, v in self.tensors().items()})

    def requires_grad_(self, names: tuple[str, ...]) -> "Gaussians":
        for k, v in self.tensors().items():
            v.requires_grad_(k in names)
        return self

    def export(self) -> dict[str, np.ndarray]:
        """Activated values as numpy: positions, scales, rotations (unit w,x,y,z), opacities, colors."""
        with torch.no_grad():
            means, scales, quats, opacities, colors = self.activated()
            norm = quats.norm(dim=-1, keepdim=True)
            unit = torch.where(norm > QUAT_FLOOR, quats / norm.clamp_min(QUAT_FLOOR), IDENTITY.to(quats))
        return {
            "positions": means.detach().cpu().numpy().astype(np.float32),
            "scales": scales.detach().cpu().numpy().astype(np.float32),
            "rotations": unit.detach().cpu().numpy().astype(np.float32),
            "opacities": opacities.detach().cpu().numpy().astype(np.float32),
            "colors": colors.detach().cpu().numpy().astype(np.float32),
        }


def mean_spacing(points: np.ndarray) -> float:
    """Mean nearest-neighbour distance of (N,3) points, floored at SPACING_FLOOR (world units)."""
    if len(points) < 2:
        return SPACING_FLOOR
    p = torch.as_tensor(points, dtype=torch.float64)
    d = torch.cdist(p, p)
    d.fill_diagonal_(math.inf)
    return max(float(d.min(dim=1).values.mean()), SPACING_FLOOR)


def seed_gaussians(
    points: np.ndarray,
    copies: int,
    spread: float,
    scale: float,
    opacity: float,
    color: float,
    isotropic: bool,
    random_init: bool,
    seed: int,
) -> tuple["Gaussians", float]:
    """``copies`` Gaussians around each of the (N,3) points; returns them and the points' mean spacing.

    ``spread`` (std-dev of the jitter) and ``scale`` (initial std-dev) are in mean point spacings
    (world units = spacing x value); ``opacity`` and ``color`` the initial values in (0, 1).
    ``random_init`` replaces the points by as many uniform in a cube (the ablation's baseline).
    Isotropic sets (physical particles) keep one scale per particle in all three axes.
    """
    generator = torch.Generator().manual_seed(seed)
    if random_init:
        points = random_points(points, generator)
    spacing = mean_spacing(points)
    base = torch.as_tensor(points, dtype=torch.float32).repeat_interleave(copies, dim=0)
    n = len(base)
    positions = base + spread * spacing * torch.randn(n, 3, generator=generator)
    log_scales = torch.full((n, 1 if isotropic else 3), math.log(max(scale * spacing, SCALE_FLOOR)))
    if isotropic:
        log_scales = log_scales.expand(n, 3).clone()
    quats = torch.zeros(n, 4)
    quats[:, 0] = 1.0
    gaussians = Gaussians(
        positions=positions,
        log_scales=log_scales,
        quats=quats,
        opacity_logits=inverse_sigmoid(torch.full((n,), float(opacity))),
        color_logits=inverse_sigmoid(torch.full((n,), float(color))),
    )
    return gaussians, spacing


@dataclass
class Targets:
    """Supervision of one frame: C cameras and what each should see (tensors)."""

    c2w: torch.Tensor  # (C, 4, 4) OpenGL camera-to-world
    K: torch.Tensor  # (C, 3, 3) pixels
    images: torch.Tensor  # (C, H, W) premultiplied grey radiance
    alphas: torch.Tensor  # (C, H, W) opacity
    weights: torch.Tensor  # (C,) loss weight of each image
    fft: torch.Tensor  # (C,) bool: the FFT loss applies (input frames only)

    def extended(self, other: "Targets") -> "Targets":
        return Targets(*(torch.cat([getattr(self, f.name), getattr(other, f.name)]) for f in fields(self)))


def render_targets(gaussians: Gaussians, targets: Targets) -> tuple[torch.Tensor, torch.Tensor]:
    """Render ``gaussians`` at every camera of ``targets``: image, alpha (C, H, W)."""
    height, width = targets.images.shape[-2:]
    return render(*gaussians.activated(), targets.c2w, targets.K, width, height)


@dataclass(frozen=True)
class FitWeights:
    alpha: float  # weight of the L1 opacity term, beside the photometric term on radiance
    fft: float  # lambda of the FFT loss (already times its warm-up)


def frame_loss(gaussians: Gaussians, targets: Targets, weights: FitWeights) -> torch.Tensor:
    """Weighted photometric + opacity L1 over all cameras, plus the FFT loss on the marked ones."""
    image, alpha = render_targets(gaussians, targets)
    loss = photometric(image, targets.images, targets.weights)
    if weights.alpha > 0:
        loss = loss + weights.alpha * ((alpha - targets.alphas).abs().mean(dim=(-2, -1)) * targets.weights).sum()
    if weights.fft > 0 and bool(targets.fft.any()):
        loss = loss + weights.fft * fft_loss(image[targets.fft], targets.images[targets.fft])
    return loss


def make_optimizer(gaussians: Gaussians, learning_rates: dict[str, float], extra: list | None = None) -> Adam:
    """Adam over the fields named in ``learning_rates`` (others frozen), plus ``extra`` param groups."""
    gaussians.requires_grad_(tuple(k for k, lr in learning_rates.items() if lr > 0))
    groups = [{"params": [getattr(gaussians, k)], "lr": lr} for k, lr in learning_rates.items() if lr > 0]
    return Adam(groups + (extra or []), eps=1e-15)


def fit(
    gaussians: Gaussians,
    optimizer: Adam,
    targets: Targets,
    steps: int,
    weights: Callable[[int], FitWeights],
    extra_loss: Callable[[], torch.Tensor] | None = None,
    prepare: Callable[[], None] | None = None,
    on_step: Callable[[int, float], None] | None = None,
) -> list[float]:
    """``steps`` Adam steps on :func:`frame_loss` (+ ``extra_loss()``); returns the loss per step.

    ``prepare()`` runs before each step's forward pass (to rebuild derived fields, such as
    positions computed from other parameters).
    """
    history = []
    for step in range(steps):
        optimizer.zero_grad()
        if prepare is not None:
            prepare()
        loss = frame_loss(gaussians, targets, weights(step))
        if extra_loss is not None:
            loss = loss + extra_loss()
        loss.backward()
        optimizer.step()
        with torch.no_grad():
            gaussians.log_scales.clamp_(math.log(SCALE_FLOOR), math.log(SCALE_CEIL))
        history.append(float(loss.detach()))
        if on_step is not None:
            on_step(step, history[-1])
    return history


@dataclass(frozen=True)
class Switches:
    """The ablation switches (paper Table 4), shared by the physical and visual stages."""

    extraction: bool = setting(True, "fit the extracted smoke (false - the raw grey frames)")
    point_init: bool = setting(True, "seed particles from the initial points (false - uniform in a cube)")
    perturbation: bool = setting(True, "local pose perturbation")
    multiview: bool = setting(True, "generated views join the loss")

    def __post_init__(self):
        check_settings(self)


@dataclass
class Supervision:
    """What the particles are fitted to, for the training frames (numpy, float32).

    ``images``/``alphas`` (T,H,W) are the extracted smoke (or the grey video frames when
    extraction is ablated, with ``alphas`` None); ``c2w``/``K`` (T,4,4)/(T,3,3) the input cameras;
    ``view_*`` the generated views (T,V,H,W), their cameras (T,V,4,4) and weights (T,V), or None.
    """

    images: np.ndarray
    alphas: np.ndarray | None
    c2w: np.ndarray
    K: np.ndarray
    view_images: np.ndarray | None = None
    view_alphas: np.ndarray | None = None
    view_c2w: np.ndarray | None = None
    view_weights: np.ndarray | None = None

    @property
    def frames(self) -> int:
        return len(self.images)

    def targets(self, t: int, view_weight: float = 1.0) -> Targets:
        """The input view of frame t (FFT loss on), then its generated views (FFT loss off), their
        weights ``w_t`` times ``view_weight``."""
        image = torch.as_tensor(self.images[t : t + 1], dtype=torch.float32)
        # without an opacity target (extraction ablated) the callers switch the opacity term off
        alpha = image if self.alphas is None else torch.as_tensor(self.alphas[t : t + 1], dtype=torch.float32)
        targets = Targets(
            c2w=torch.as_tensor(self.c2w[t : t + 1], dtype=torch.float32),
            K=torch.as_tensor(self.K[t : t + 1], dtype=torch.float32),
            images=image,
            alphas=alpha,
            weights=torch.ones(1),
            fft=torch.ones(1, dtype=torch.bool),
        )
        if self.view_images is None:
            return targets
        count = self.view_images.shape[1]
        views = Targets(
            c2w=torch.as_tensor(self.view_c2w[t], dtype=torch.float32),
            K=torch.as_tensor(np.repeat(self.K[t : t + 1], count, axis=0), dtype=torch.float32),
            images=torch.as_tensor(self.view_images[t], dtype=torch.float32),
            alphas=torch.as_tensor(self.view_alphas[t], dtype=torch.float32),
            weights=view_weight * torch.as_tensor(self.view_weights[t], dtype=torch.float32),
            fft=torch.zeros(count, dtype=torch.bool),
        )
        return targets.extended(views)

    def downsized(self, max_side: int) -> "Supervision":
        """The same supervision with its long side at most ``max_side`` px: images area-averaged
        (:func:`wildsmoke.core.imaging.resize_stack`), K scaled with them
        (:func:`wildsmoke.core.geometry.scale_intrinsics`); itself when it is that small already."""
        height, width = self.images.shape[-2:]
        size = working_size(height, width, max_side)
        if size == (height, width):
            return self

        def shrink(stack: np.ndarray | None) -> np.ndarray | None:
            if stack is None:
                return None
            flat = stack.reshape(-1, height, width)
            return resize_stack(flat, size).reshape(*stack.shape[:-2], *size)

        return Supervision(
            images=shrink(self.images),
            alphas=shrink(self.alphas),
            c2w=self.c2w,
            K=scale_intrinsics(np.asarray(self.K, np.float32), (height, width), size),
            view_images=shrink(self.view_images),
            view_alphas=shrink(self.view_alphas),
            view_c2w=self.view_c2w,
            view_weights=self.view_weights,
        )

    def mean_color(self) -> float:
        """Mean grey value of the smoke (radiance over opacity), for initial particle colours."""
        if self.alphas is None:
            return float(np.clip(self.images.mean(), COLOR_MIN, COLOR_MAX))
        return float(np.clip(radiance_per_opacity(self.images, self.alphas), COLOR_MIN, COLOR_MAX))


# Initial grey values are kept inside (COLOR_MIN, COLOR_MAX) so their logits are finite.
COLOR_MIN, COLOR_MAX = 0.05, 0.95


def random_points(points: np.ndarray, generator: torch.Generator) -> np.ndarray:
    """As many points as ``points``, uniform in a cube 1.5x the points' largest radius (ablation)."""
    radius = max(float(np.linalg.norm(points - points.mean(axis=0), axis=1).max()), SPACING_FLOOR) * 1.5
    cube = (torch.rand(len(points), 3, generator=generator) * 2 - 1) * radius
    return (cube.numpy() + points.mean(axis=0)).astype(np.float32)


def build_supervision(
    smoke: np.ndarray,
    alpha: np.ndarray,
    frames: np.ndarray | None,
    c2w: np.ndarray,
    K: np.ndarray,
    train: int,
    switches: Switches,
    views: dict[str, np.ndarray] | None,
) -> Supervision:
    """The training frames' supervision under ``switches``.

    ``smoke``/``alpha`` (T,H,W) extracted smoke; ``frames`` (T,H,W,3) the video (needed only when
    extraction is off: grey frames, no opacity target; else may be None); ``views`` the arrays of
    views.h5 (``images``, ``alpha``, ``c2w``, ``weights``), used when multiview is on.
    """
    if switches.extraction:
        images, alphas = smoke[:train], alpha[:train]
    else:
        if frames is None:
            raise ValueError("build_supervision: the ablation without extraction fits the video frames; none were given")
        images, alphas = frames[:train].astype(np.float32).mean(axis=-1), None
    sup = Supervision(
        images=np.asarray(images, np.float32),  # a float32 input is not copied
        alphas=None if alphas is None else np.asarray(alphas, np.float32),
        c2w=c2w[:train],
        K=K[:train],
    )
    if switches.multiview and views is not None:
        sup.view_images, sup.view_alphas = views["images"][:train], views["alpha"][:train]
        sup.view_c2w, sup.view_weights = views["c2w"][:train], views["weights"][:train]
    return sup
