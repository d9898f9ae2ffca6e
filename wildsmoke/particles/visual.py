"""Visual particles: grey 3D Gaussians fitted frame by frame, advected by the physical particles.

Frame 0 starts from the initial points (``copies_per_point`` jittered Gaussians per point) and
is fitted for ``first_frame_iterations``; each later training frame starts from the previous
one moved by the physical particles' displacement, interpolated at each Gaussian as
``sum_j W(|p - x_j|) d_j / max(sum_j W, 1e-8)`` (poly6 kernel W of the PBF kernel radius),
and is fitted for ``iterations_per_frame``. Fitted per frame: grey value, opacity, scale,
rotation, and a position refinement (``position_lr``; 0 keeps the advected positions).

Loss per step: photometric ``0.8 L1 + 0.2 D-SSIM`` on the input frame and on the generated
views times their weights, an opacity L1 (``alpha_weight``), the FFT loss on the input frame
only (lambda ``fft_weight`` with a linear warm-up over ``fft_warmup`` steps), and, for local
pose perturbation, after ``PERTURB_START`` of a frame's steps, the cameras of frames
``(t + dt) mod T`` with the render at that moment as their target, dt growing from
``perturb_dt_min`` to ``perturb_dt_max`` over the training frames.

Future frames (after the training frames) are never fitted: the last fitted particles are
advected by the physical displacement, their colour, opacity and rotation held, and each
Gaussian's axes stretch with the displacement field: axis
r_k (a column of its rotation) is scaled by ``|(I + J) r_k|``, J the displacement's gradient at
its centre (central differences ``STRETCH_STEP`` kernel radii wide). That is the axis length of
``F Sigma F^T``, F = I + J, to first order in J; the shear that would turn the axes is dropped.
The density is carried, not divided by the volume change, as semi-Lagrangian smoke advection
carries it. J is scaled down where any of its samples has under ``STRETCH_FULL_WEIGHT`` of
kernel weight: where the physical particles are sparse against their kernel (ScalarFlow), the
field jumps from one particle to the next, and unguarded, Gaussians would stretch by a quarter
a frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
import torch

from wildsmoke.particles.gaussians import (
    FitWeights,
    Gaussians,
    Supervision,
    Switches,
    Targets,
    fit,
    make_optimizer,
    render_targets,
    seed_gaussians,
)
from wildsmoke.particles.losses import warmup
from wildsmoke.particles.pbf.solver import kernel_interpolate, poly6_peak, visual_velocity
from wildsmoke.render.splat.projection import quat_to_rotmat
from wildsmoke.settings import check_settings, setting

# Local pose perturbation: the fraction of a frame's steps before the perturbed targets join.
PERTURB_START = 0.5
# Central-difference step of the future frames' displacement gradient (the stretch), in kernel radii:
# half a radius averages the gradient over the kernel's core instead of one neighbour's jump.
STRETCH_STEP = 0.5
# The gradient is trusted in full where each of its six samples has at least this kernel weight,
# in units of W(0) (one particle at the sample); below it, it is scaled down in proportion, to
# zero where a sample has no particle in reach. Where particles are sparse against the kernel,
# the interpolated field jumps from one particle's velocity to the next, and its differences are
# that jump, not a stretch.
STRETCH_FULL_WEIGHT = 1.0
# A Gaussian's axis is never stretched by less than this factor (a displacement field that
# folds an axis onto itself would otherwise give a zero scale and log(0)).
MIN_STRETCH = 1e-3


@dataclass(frozen=True)
class VisualConfig:
    copies_per_point: int = setting(8, "Gaussians seeded around each initial point", minimum=1, maximum=64)
    init_spread: float = setting(0.5, "std-dev of the seeding jitter, in mean point spacings", exclusive_minimum=0.0)
    init_scale: float = setting(0.5, "initial std-dev of each Gaussian, in mean point spacings", exclusive_minimum=0.0)
    init_opacity: float = setting(0.1, "initial opacity", exclusive_minimum=0, exclusive_maximum=1)
    first_frame_iterations: int = setting(300, "Adam steps on frame 0", minimum=1)
    iterations_per_frame: int = setting(40, "Adam steps on each later training frame", minimum=0)
    first_position_lr: float = setting(
        0.002, "Adam learning rate of the positions on frame 0, world units per step", exclusive_minimum=0.0, maximum=1.0
    )
    position_lr: float = setting(
        0.0002, "Adam learning rate of the position refinement after advection, later frames", exclusive_minimum=0.0, maximum=1.0
    )
    color_lr: float = setting(
        0.0025, "Adam learning rate of the Gaussians' colour (logit units; FluidNexus's)", exclusive_minimum=0.0, maximum=1.0
    )
    opacity_lr: float = setting(
        0.05, "Adam learning rate of the Gaussians' opacity (logit units)", exclusive_minimum=0.0, maximum=1.0
    )
    scale_lr: float = setting(
        0.005, "Adam learning rate of the Gaussians' scales (log units)", exclusive_minimum=0.0, maximum=1.0
    )
    rotation_lr: float = setting(
        0.001, "Adam learning rate of the Gaussians' rotations (quaternion units)", exclusive_minimum=0.0, maximum=1.0
    )
    alpha_weight: float = setting(0.2, "L1 on opacity beside the photometric term", minimum=0.0)
    view_weight: float = setting(1.0, "multiplies the generated views' weights w_t (the input frame weighs 1)", minimum=0.0)
    max_side_px: int = setting(
        128, "long side the particles are fitted at; larger frames are area-averaged down", unit="px", minimum=16, maximum=4096
    )
    fft_weight: float = setting(0.001, "lambda of the FFT loss (paper)", minimum=0.0)
    fft_warmup: int = setting(100, "steps of linear warm-up of the FFT loss, counted over all frames", minimum=0)
    perturb_dt_min: int = setting(2, "local pose perturbation: frame offset at the first frame (paper: 2 -> 4)", minimum=1)
    perturb_dt_max: int = setting(4, "... and at the last training frame", minimum=0)
    seed: int = setting(0, "seeds the Gaussians' initial jitter", minimum=0)

    def __post_init__(self):
        check_settings(self)
        if self.perturb_dt_min > self.perturb_dt_max:
            raise ValueError(
                f"VisualConfig: perturb_dt_min = {self.perturb_dt_min} exceeds perturb_dt_max = {self.perturb_dt_max}"
            )


@dataclass
class VisualResult:
    frames: list[dict[str, np.ndarray]]  # per frame: positions, scales, rotations, opacities, colors
    losses: np.ndarray  # (steps,) loss of every step, all frames in order
    frame_of_step: np.ndarray  # (steps,) the frame each step fitted


def perturbation_offset(t: int, frames: int, config: VisualConfig) -> int:
    """dt of frame t: perturb_dt_min at the first frame, growing linearly to perturb_dt_max."""
    span = max(frames - 1, 1)
    return int(round(config.perturb_dt_min + (config.perturb_dt_max - config.perturb_dt_min) * t / span))


def axis_stretch(
    positions: np.ndarray, quats: torch.Tensor, before: np.ndarray, displacement: np.ndarray, radius: float
) -> np.ndarray:
    """Factors (N,3) >= MIN_STRETCH by which the displacement field (M,3) at ``before`` (M,3) stretches
    the axes of Gaussians at ``positions`` (N,3) with rotations ``quats`` (N,4): ``|(I + J) r_k|``,
    J scaled down where the kernel has few particles in reach (STRETCH_FULL_WEIGHT)."""
    step = STRETCH_STEP * radius
    offsets = np.concatenate([np.eye(3), -np.eye(3)]) * step  # +x, +y, +z, -x, -y, -z
    samples = (positions[None] + offsets[:, None]).reshape(-1, 3)  # one kernel pass for all six
    field, weight = kernel_interpolate(samples, before, displacement, radius)
    field = field.reshape(6, len(positions), 3)
    gradient = np.transpose((field[:3] - field[3:]) / (2.0 * step), (1, 2, 0))  # (N, 3 components, 3 axes)
    full_weight = STRETCH_FULL_WEIGHT * poly6_peak(radius)  # > 0: radius > 0 (kernel_interpolate)
    trust = np.clip(weight.reshape(6, len(positions)).min(axis=0) / full_weight, 0.0, 1.0)
    gradient = gradient * trust[:, None, None]
    axes = quat_to_rotmat(quats.detach().double()).numpy()  # columns r_k
    stretched = axes + gradient @ axes
    return np.maximum(np.linalg.norm(stretched, axis=1), MIN_STRETCH)


def advect(gaussians: Gaussians, before: np.ndarray, after: np.ndarray, radius: float, stretch: bool = False) -> Gaussians:
    """Move the Gaussians by the physical particles' displacement ``after - before`` (M,3), kernel ``radius`` (world);
    ``stretch``: also stretch their axes with it (:func:`axis_stretch`)."""
    moved = gaussians.detached()
    positions = moved.positions.numpy()
    displacement = after - before
    shift = visual_velocity(positions, before, displacement, radius)
    if stretch:
        factors = axis_stretch(positions, moved.quats, before, displacement, radius)
        moved.log_scales = moved.log_scales + torch.as_tensor(np.log(factors), dtype=torch.float32)
    moved.positions = torch.as_tensor(positions + shift, dtype=torch.float32)
    return moved


def _perturbed(gaussians: Gaussians, supervision: Supervision, t: int, dt: int) -> Targets:
    """The camera of frame (t + dt) mod T with the current render as its target (no gradient)."""
    s = (t + dt) % supervision.frames
    cams = Targets(
        c2w=torch.as_tensor(supervision.c2w[s : s + 1], dtype=torch.float32),
        K=torch.as_tensor(supervision.K[s : s + 1], dtype=torch.float32),
        images=torch.zeros(1, *supervision.images.shape[-2:]),
        alphas=torch.zeros(1, *supervision.images.shape[-2:]),
        weights=torch.ones(1),
        fft=torch.zeros(1, dtype=torch.bool),
    )
    with torch.no_grad():
        cams.images, cams.alphas = render_targets(gaussians, cams)
    return cams


def train_visual(
    supervision: Supervision,
    points: np.ndarray,
    physical_positions: np.ndarray,
    kernel_radius: float,
    config: VisualConfig,
    switches: Switches,
    total_frames: int,
    on_frame: Callable[[int], None] | None = None,
) -> VisualResult:
    """Fit the training frames of ``supervision`` and advect into the future (module docstring).

    ``points`` (N,3) initial smoke points; ``physical_positions`` (total_frames, M, 3) world;
    ``kernel_radius`` the PBF kernel radius in world units. Returns every frame's particles. The
    supervision is brought to at most ``config.max_side_px`` on the long side (:meth:`Supervision.downsized`).
    """
    supervision = supervision.downsized(config.max_side_px)
    gaussians, _ = seed_gaussians(
        points,
        config.copies_per_point,
        config.init_spread,
        config.init_scale,
        config.init_opacity,
        supervision.mean_color(),
        isotropic=False,
        random_init=not switches.point_init,
        seed=config.seed,
    )
    alpha_weight = config.alpha_weight if supervision.alphas is not None else 0.0
    frames, losses, frame_of_step = [], [], []
    step_count = [0]

    def weights(_step: int) -> FitWeights:
        return FitWeights(alpha=alpha_weight, fft=config.fft_weight * warmup(step_count[0], config.fft_warmup))

    def count(_step: int, _loss: float) -> None:
        step_count[0] += 1

    for t in range(supervision.frames):
        if t > 0:
            gaussians = advect(gaussians, physical_positions[t - 1], physical_positions[t], kernel_radius)
        first = t == 0
        steps = config.first_frame_iterations if first else config.iterations_per_frame
        rates = {
            "positions": config.first_position_lr if first else config.position_lr,
            "log_scales": config.scale_lr,
            "quats": config.rotation_lr,
            "opacity_logits": config.opacity_lr,
            "color_logits": config.color_lr,
        }
        optimizer = make_optimizer(gaussians, rates)
        targets = supervision.targets(t, config.view_weight)
        plain = int(math.ceil(steps * PERTURB_START)) if switches.perturbation else steps
        history = fit(gaussians, optimizer, targets, plain, weights, on_step=count)
        if switches.perturbation and steps > plain:
            dt = perturbation_offset(t, supervision.frames, config)
            targets = targets.extended(_perturbed(gaussians, supervision, t, dt))
            history += fit(gaussians, optimizer, targets, steps - plain, weights, on_step=count)
        losses += history
        frame_of_step += [t] * len(history)
        frames.append(gaussians.export())
        if on_frame is not None:
            on_frame(t)
    for t in range(supervision.frames, total_frames):
        gaussians = advect(gaussians, physical_positions[t - 1], physical_positions[t], kernel_radius, stretch=True)
        frames.append(gaussians.export())
        if on_frame is not None:
            on_frame(t)
    return VisualResult(frames=frames, losses=np.asarray(losses, np.float32), frame_of_step=np.asarray(frame_of_step, np.int32))
