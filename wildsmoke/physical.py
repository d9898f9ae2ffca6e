"""Physical particles: position-based fluids fitted to the smoke frame by frame (FluidNexus).

The particles are seeded around the initial points (``copies_per_point`` each) and rendered
as isotropic grey Gaussians of std-dev ``render_scale`` mean point spacings (so the smoke
frames can supervise them). Frame 0: positions, opacities and grey values are fitted for
``first_frame_iterations``. Each later training frame: one PBF step (:func:`wildsmoke.pbf.step`,
the world scaled into PBF units by :func:`wildsmoke.pbf.world_scale`) predicts the positions;
a correction of the predicted positions is then optimised for ``iterations_per_frame`` against
the frame's smoke (input view and generated views, as the visual particles are) plus
``density_weight`` times the PBF density-constraint loss. The velocity carried to the next
step is the corrected displacement over the PBF time step.

Learnable buoyancy: an unconstrained scalar mapped into the config's bounded range. Its
gradient comes through the PBF prediction linearised in the buoyancy: the force adds
``b dt^2`` to the predicted height before the constraint projection, so the fitted positions
are ``x_pbf(b0) + (b - b0) dt^2 e_y + correction`` with ``b0`` the value used in the step
(first-order in b; the constraint's dependence on b is neglected).

Future frames: PBF steps with the learned buoyancy and nothing fitted.
Output positions are world units; velocities world units per second at the video's fps.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import torch

from wildsmoke import pbf
from wildsmoke.particles import (
    FitWeights,
    Supervision,
    Switches,
    fit,
    make_optimizer,
    seed_gaussians,
)


@dataclass(frozen=True)
class PhysicalConfig:
    copies_per_point: int = 4  # physical particles seeded around each initial point
    init_spread: float = 0.5  # std-dev of the seeding jitter, in mean point spacings
    render_scale: float = 0.7  # isotropic render std-dev, in mean point spacings
    init_opacity: float = 0.2  # initial opacity of a particle's Gaussian, (0, 1)
    first_frame_iterations: int = 200  # Adam steps on frame 0
    iterations_per_frame: int = 20  # Adam steps on each later training frame
    first_position_lr: float = 0.002  # world units per step, frame 0
    position_lr: float = 0.001  # correction of the PBF prediction, world units per step
    color_lr: float = 0.0025
    opacity_lr: float = 0.05
    buoyancy_lr: float = 0.05  # on the unconstrained buoyancy parameter
    buoyancy_init: float = 0.5  # initial buoyancy, as a fraction of [buoyancy_min, buoyancy_max]
    density_weight: float = 1.0  # weight of the PBF density-constraint loss
    alpha_weight: float = 0.2  # L1 on opacity beside the photometric term
    view_weight: float = 1.0  # multiplies the generated views' weights w_t (the input frame weighs 1)
    seed: int = 0


def check_config(config: PhysicalConfig) -> None:
    if config.copies_per_point < 1 or config.first_frame_iterations < 1 or config.iterations_per_frame < 0:
        raise ValueError(f"physical: copies_per_point, first_frame_iterations >= 1, iterations_per_frame >= 0 expected, got {config}")
    if not 0.0 < config.buoyancy_init < 1.0:
        raise ValueError(f"physical: buoyancy_init = {config.buoyancy_init}: expected (0, 1), a fraction of the buoyancy range")


@dataclass
class PhysicalResult:
    positions: np.ndarray  # (T, M, 3) world units
    velocities: np.ndarray  # (T, M, 3) world units per second
    buoyancy: float  # learned buoyancy, PBF units (see pbf.PBFConfig)
    buoyancy_per_frame: np.ndarray  # (T_train,) its value after each frame
    world_scale: float  # PBF units per world unit
    render_scale: float  # particles' render std-dev, world units
    kernel_radius: float  # PBF kernel radius in world units
    losses: np.ndarray  # (steps,) loss per step
    frame_of_step: np.ndarray  # (steps,)


def train_physical(
    supervision: Supervision,
    points: np.ndarray,
    fps: float,
    config: PhysicalConfig,
    pbf_config: pbf.PBFConfig,
    switches: Switches,
    total_frames: int,
    on_frame: Callable[[int], None] | None = None,
) -> PhysicalResult:
    """Fit the physical particles to the training frames and simulate the rest (module docstring)."""
    check_config(config)
    gaussians, spacing = seed_gaussians(points, config.copies_per_point, config.init_spread, config.render_scale, config.init_opacity,
                                        supervision.mean_color(), isotropic=True, random_init=not switches.point_init, seed=config.seed)
    alpha_weight = config.alpha_weight if supervision.alphas is not None else 0.0
    plain = FitWeights(alpha=alpha_weight, fft=0.0)
    rates = {"positions": config.first_position_lr, "opacity_logits": config.opacity_lr, "color_logits": config.color_lr}
    losses, frame_of_step = [], []

    history = fit(gaussians, make_optimizer(gaussians, rates), supervision.targets(0, config.view_weight), config.first_frame_iterations, lambda _: plain)
    losses += history
    frame_of_step += [0] * len(history)
    if on_frame is not None:
        on_frame(0)

    scale = pbf.world_scale(gaussians.positions.detach().numpy(), pbf_config)
    dt = pbf_config.dt
    lo, hi = pbf_config.buoyancy_min, pbf_config.buoyancy_max
    raw_buoyancy = pbf.buoyancy_to_unconstrained(torch.tensor(lo + config.buoyancy_init * (hi - lo)), pbf_config)
    raw_buoyancy = raw_buoyancy.clone().requires_grad_(True)
    up = torch.tensor([0.0, 1.0, 0.0])

    positions = [gaussians.positions.detach().numpy().copy()]
    velocities = [np.zeros_like(positions[0])]
    pbf_velocity = np.zeros_like(positions[0])  # PBF units per PBF time step
    buoyancy_trace = [float(pbf.buoyancy_from_unconstrained(raw_buoyancy.detach(), pbf_config))]

    for t in range(1, total_frames):
        b0 = float(pbf.buoyancy_from_unconstrained(raw_buoyancy.detach(), pbf_config))
        predicted, predicted_velocity = pbf.step(positions[-1] * scale, pbf_velocity, b0, pbf_config)
        if t < supervision.frames:
            base = torch.as_tensor(predicted / scale, dtype=torch.float32)
            correction = torch.zeros_like(base, requires_grad=True)
            nbrs = pbf.neighbours(predicted, pbf_config.kernel_radius, pbf_config.max_neighbours)

            def place() -> None:
                b = pbf.buoyancy_from_unconstrained(raw_buoyancy, pbf_config)
                gaussians.positions = base + ((b - b0) * dt * dt / scale) * up + correction

            def extra() -> torch.Tensor:
                return config.density_weight * pbf.density_loss(gaussians.positions * scale, nbrs, pbf_config)

            optimizer = make_optimizer(
                gaussians, {"opacity_logits": config.opacity_lr, "color_logits": config.color_lr},
                extra=[{"params": [correction], "lr": config.position_lr}, {"params": [raw_buoyancy], "lr": config.buoyancy_lr}],
            )

            history = fit(gaussians, optimizer, supervision.targets(t, config.view_weight), config.iterations_per_frame, lambda _: plain, extra,
                          prepare=place)
            place()
            current = gaussians.positions.detach().numpy().copy()
            gaussians.positions = torch.as_tensor(current)
            losses += history
            frame_of_step += [t] * len(history)
            buoyancy_trace.append(float(pbf.buoyancy_from_unconstrained(raw_buoyancy.detach(), pbf_config)))
            pbf_velocity = (current - positions[-1]) * scale / dt
        else:
            current = (predicted / scale).astype(np.float32)
            pbf_velocity = predicted_velocity
        velocities.append(((current - positions[-1]) * fps).astype(np.float32))
        positions.append(current.astype(np.float32))
        if on_frame is not None:
            on_frame(t)

    return PhysicalResult(
        positions=np.stack(positions),
        velocities=np.stack(velocities),
        buoyancy=buoyancy_trace[-1],
        buoyancy_per_frame=np.asarray(buoyancy_trace, np.float32),
        world_scale=float(scale),
        render_scale=float(config.render_scale * spacing),
        kernel_radius=float(pbf_config.kernel_radius / scale),
        losses=np.asarray(losses, np.float32),
        frame_of_step=np.asarray(frame_of_step, np.int32),
    )
