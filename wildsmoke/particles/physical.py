"""Physical particles: position-based fluids fitted to the smoke frame by frame (FluidNexus).

The particles are seeded around the initial points (``copies_per_point`` each) and rendered
as isotropic grey Gaussians of std-dev ``render_scale`` mean point spacings (so the smoke
frames can supervise them). Frame 0: positions, opacities and grey values are fitted for
``first_frame_iterations``. Each later training frame: one PBF step (:func:`wildsmoke.particles.pbf.solver.step`,
the world scaled into PBF units by :func:`wildsmoke.particles.pbf.solver.world_scale`) predicts the positions;
a correction of the predicted positions is then optimised for ``iterations_per_frame`` against
the frame's smoke (input view and generated views, as the visual particles are) plus
``density_weight`` times the PBF density-constraint loss. The velocity carried to the next
step is the corrected displacement over the PBF time step.

Learnable buoyancy: an unconstrained scalar mapped into the config's bounded range. Its
gradient comes through the PBF prediction linearised in the buoyancy: the force adds
``b dt^2`` to the predicted height before the constraint projection, so the fitted positions
are ``x_pbf(b0) + (b - b0) dt^2 e_y + correction`` with ``b0`` the value used in the step
(first-order in b; the constraint's dependence on b is neglected).

Future frames: PBF steps with the learned buoyancy and nothing fitted. They start from the
smoke's own motion at the last training frame across each particle's line of sight,
:func:`flow_velocity` (the optical flow of the input view's smoke over the last ``FLOW_LAGS``
frames, lifted to the particle), and nothing along it, which one view cannot see: each frame's
correction is fitted to that frame alone, so the last fitted step carries that frame's residual,
most of all along the sight. The future's PBF steps enforce only ``rho <= rho0`` and have no gas
drag (``FUTURE_UNILATERAL``, ``FUTURE_GAS_DRAG``): nothing corrects them any more, and the
bilateral constraint (which pulls the sparse edge of the cloud together) and the drag (which
slows it) would shrink and stall the plume.
Output positions are world units; velocities world units per second at the video's fps.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable

import cv2
import numpy as np
import torch

from wildsmoke.core.geometry import MIN_DEPTH, project_gl
from wildsmoke.particles.gaussians import (
    FitWeights,
    Supervision,
    Switches,
    fit,
    make_optimizer,
    seed_gaussians,
)
from wildsmoke.particles.pbf import solver as pbf_solver
from wildsmoke.particles.pbf.neighbours import neighbours
from wildsmoke.particles.pbf.solver import PBFConfig, buoyancy_from_unconstrained, buoyancy_to_unconstrained, density_loss, step
from wildsmoke.settings import check_settings, setting

# Smoke images are scaled to 8 bits for the optical flow by their 99.9th percentile
# (FLOW_IMAGE_PERCENTILE), floored at FLOW_IMAGE_FLOOR so that black frames divide by no zero.
FLOW_IMAGE_PERCENTILE = 99.9
FLOW_IMAGE_FLOOR = 1e-6
# A point whose pixel holds less smoke than this fraction of that scale sees no texture to
# follow (the flow there is the smoothing's guess): its velocity is left zero.
FLOW_SMOKE_LEVEL = 0.01
# Farneback flow settings (pyramid scale, levels, window px, iterations, poly_n, poly_sigma,
# flags): OpenCV's suggested values with a 15 px window. Smoke is smooth, and on the asset bench
# this flow predicted the future better than the DIS flow the other stages use.
FARNEBACK = (0.5, 3, 15, 3, 5, 1.2, 0)
# A projection Jacobian J (2x3) with det(J J^T) below this (px^2 per world unit, squared) has
# no usable inverse: that point's velocity is left zero for that lag.
JACOBIAN_DET_FLOOR = 1e-12


# Frame gaps whose optical flows the future's starting velocity averages (flow_velocity).
FLOW_LAGS = (2, 3, 4)
# The future's PBF steps: the one-sided density constraint (PBFConfig.unilateral) and no gas drag.
FUTURE_UNILATERAL = True
FUTURE_GAS_DRAG = 0.0


@dataclass(frozen=True)
class PhysicalConfig:
    copies_per_point: int = setting(4, "physical particles seeded around each initial point", minimum=1, maximum=64)
    init_spread: float = setting(0.5, "std-dev of the seeding jitter, in mean point spacings", exclusive_minimum=0.0)
    render_scale: float = setting(0.7, "isotropic render std-dev, in mean point spacings", exclusive_minimum=0.0)
    init_opacity: float = setting(0.2, "initial opacity of a particle's Gaussian", exclusive_minimum=0, exclusive_maximum=1)
    first_frame_iterations: int = setting(200, "Adam steps on frame 0", minimum=1)
    iterations_per_frame: int = setting(20, "Adam steps on each later training frame", minimum=0)
    first_position_lr: float = setting(
        0.002, "Adam learning rate of the positions on frame 0, world units per step", exclusive_minimum=0.0, maximum=1.0
    )
    position_lr: float = setting(
        0.001,
        "Adam learning rate of the correction to the PBF prediction, world units per step",
        exclusive_minimum=0.0,
        maximum=1.0,
    )
    color_lr: float = setting(
        0.0025, "Adam learning rate of the particles' colour (logit units)", exclusive_minimum=0.0, maximum=1.0
    )
    opacity_lr: float = setting(
        0.05, "Adam learning rate of the particles' opacity (logit units)", exclusive_minimum=0.0, maximum=1.0
    )
    buoyancy_lr: float = setting(
        0.05, "Adam learning rate of the unconstrained buoyancy parameter", exclusive_minimum=0.0, maximum=1.0
    )
    buoyancy_init: float = setting(
        0.5, "initial buoyancy, as a fraction of [buoyancy_min, buoyancy_max]", exclusive_minimum=0.0, exclusive_maximum=1.0
    )
    density_weight: float = setting(1.0, "weight of the PBF density-constraint loss", minimum=0.0)
    alpha_weight: float = setting(0.2, "L1 on opacity beside the photometric term", minimum=0.0)
    view_weight: float = setting(1.0, "multiplies the generated views' weights w_t (the input frame weighs 1)", minimum=0.0)
    max_side_px: int = setting(
        128, "long side the particles are fitted at; larger frames are area-averaged down", unit="px", minimum=16, maximum=4096
    )
    seed: int = setting(0, "seeds the particles' initial jitter", minimum=0)

    def __post_init__(self):
        check_settings(self)


def _projection_jacobian(points: np.ndarray, c2w: np.ndarray, k: np.ndarray) -> np.ndarray:
    """d(pixel)/d(world point) (N,2,3) of :func:`wildsmoke.core.geometry.project_gl` (zero behind the camera)."""
    rotation = c2w[:3, :3]
    xc = (points - c2w[:3, 3]) @ rotation
    depth = -xc[:, 2]
    d = np.where(depth > MIN_DEPTH, depth, np.inf)  # behind the camera: no derivative
    fx, fy = k[0, 0], k[1, 1]
    zero = np.zeros_like(d)
    # u = fx x / d + cx, v = cy - fy y / d, d = -z: derivatives in camera coordinates
    j_cam = np.stack(
        [np.stack([fx / d, zero, fx * xc[:, 0] / d**2], axis=1), np.stack([zero, -fy / d, -fy * xc[:, 1] / d**2], axis=1)], axis=1
    )
    return j_cam @ rotation.T


def flow_velocity(
    positions: np.ndarray, images: np.ndarray, c2w: np.ndarray, K: np.ndarray, frame: int, lags: tuple[int, ...]
) -> np.ndarray:
    """The smoke's velocity at world points, world units per frame (M,3), from the input view's flow.

    ``positions`` (M,3) where the points are at ``frame``; ``images`` (T,H,W) the input view's
    smoke, cameras ``c2w`` (T,4,4) OpenGL and ``K`` (T,3,3). For each lag L (those with
    ``frame - L >= 0``): Farneback flow from ``frame`` back to ``frame - L``, sampled at each point's
    pixel, less the camera's own motion of the point, is ``J v L`` with ``J`` the projection
    Jacobian at ``frame - L``; ``v`` is its least-norm solution (no motion along the line of
    sight, which one view cannot see). The lags' velocities are averaged. Points behind either
    camera, outside the image or on no smoke (``FLOW_SMOKE_LEVEL``) get zero for that lag.
    """
    points = np.asarray(positions, np.float64)
    height, width = images.shape[1:]
    velocity = np.zeros_like(points)
    usable = [lag for lag in lags if frame - lag >= 0]
    if not usable or len(points) == 0:
        return velocity.astype(np.float32)
    scale = max(float(np.percentile(images[: frame + 1], FLOW_IMAGE_PERCENTILE)), FLOW_IMAGE_FLOOR)

    def to_u8(image: np.ndarray) -> np.ndarray:
        return (np.clip(image / scale, 0.0, 1.0) * 255.0).round().astype(np.uint8)

    uv_now, depth_now = project_gl(points, c2w[frame], K[frame])
    front_now = depth_now > MIN_DEPTH
    pixel = np.round(uv_now).astype(np.int64)
    inside = front_now & (pixel[:, 0] >= 0) & (pixel[:, 0] < width) & (pixel[:, 1] >= 0) & (pixel[:, 1] < height)
    pixel = np.clip(pixel, 0, [width - 1, height - 1])
    inside &= images[frame][pixel[:, 1], pixel[:, 0]] >= FLOW_SMOKE_LEVEL * scale
    for lag in usable:
        back = cv2.calcOpticalFlowFarneback(to_u8(images[frame]), to_u8(images[frame - lag]), None, *FARNEBACK)
        uv_then, depth_then = project_gl(points, c2w[frame - lag], K[frame - lag])
        jacobian = _projection_jacobian(points, c2w[frame - lag], K[frame - lag])
        # the point was at x - L v at frame - L: uv_then - L J v = uv_now + back flow
        observed = uv_then - uv_now - back[pixel[:, 1], pixel[:, 0]]
        jjt = jacobian @ jacobian.transpose(0, 2, 1)
        det = np.linalg.det(jjt)
        ok = inside & (depth_then > MIN_DEPTH) & (det > JACOBIAN_DET_FLOOR)
        safe = np.where(ok[:, None, None], jjt, np.eye(2))
        solution = (jacobian.transpose(0, 2, 1) @ np.linalg.solve(safe, observed[..., None]))[..., 0] / lag
        velocity += np.where(ok[:, None], solution, 0.0)
    return (velocity / len(usable)).astype(np.float32)


@dataclass
class PhysicalResult:
    positions: np.ndarray  # (T, M, 3) world units
    velocities: np.ndarray  # (T, M, 3) world units per second
    future_start_velocity: np.ndarray  # (M, 3) world units per second the future starts from (zeros without a future)
    buoyancy: float  # learned buoyancy, PBF units (see PBFConfig)
    buoyancy_per_frame: np.ndarray  # (T_train,) its value after each frame
    world_scale: float  # PBF units per world unit
    render_scale: float  # particles' render std-dev, world units
    kernel_radius: float  # PBF kernel radius in world units
    losses: np.ndarray  # (steps,) loss per step
    frame_of_step: np.ndarray  # (steps,)


def physical_summary(result: PhysicalResult, train: int, total: int) -> list[str]:
    """Lines for the log: the fitted buoyancy, scale and loss; with a future, the speed it starts from."""
    lines = [
        f"buoyancy {result.buoyancy:.4g} (PBF units), world scale {result.world_scale:.4g}, "
        f"{result.positions.shape[1]} particles, final loss {float(result.losses[-1]):.4f}"
    ]
    if total > train:
        lines.append(
            "future starts from the smoke's flow: mean speed "
            f"{float(np.linalg.norm(result.future_start_velocity, axis=1).mean()):.4g} world units / s "
            f"(last fitted step: {float(np.linalg.norm(result.velocities[train - 1], axis=1).mean()):.4g})"
        )
    return lines


def physical_file(result: PhysicalResult, train: int, fps: float, pbf_config: PBFConfig) -> tuple[dict, dict]:
    """The datasets and attributes of ``physical.h5`` (formats: io/formats.py)."""
    datasets = {
        "positions": result.positions,
        "velocities": result.velocities,
        "future_start_velocity": result.future_start_velocity,
        "losses": result.losses,
        "frame_of_step": result.frame_of_step,
        "buoyancy_per_frame": result.buoyancy_per_frame,
    }
    attrs = {
        "buoyancy": result.buoyancy,
        "world_scale": result.world_scale,
        "render_scale": result.render_scale,
        "kernel_radius": result.kernel_radius,
        "train_frames": train,
        "fps": fps,
        "pbf_dt": pbf_config.dt,
    }
    return datasets, attrs


def _across_sight(velocity: np.ndarray, positions: np.ndarray, c2w: np.ndarray) -> np.ndarray:
    """Velocities (M,3): the part of ``velocity`` across each point's line of sight from camera ``c2w``."""
    sight = positions - c2w[:3, 3]
    sight = sight / np.maximum(np.linalg.norm(sight, axis=1, keepdims=True), MIN_DEPTH)
    return (velocity - np.sum(velocity * sight, axis=1, keepdims=True) * sight).astype(np.float32)


def train_physical(
    supervision: Supervision,
    points: np.ndarray,
    fps: float,
    config: PhysicalConfig,
    pbf_config: PBFConfig,
    switches: Switches,
    total_frames: int,
    on_frame: Callable[[int], None] | None = None,
) -> PhysicalResult:
    """Fit the physical particles to the training frames and simulate the rest (module docstring), the
    supervision brought to at most ``config.max_side_px`` on the long side (:meth:`Supervision.downsized`)."""
    supervision = supervision.downsized(config.max_side_px)
    gaussians, spacing = seed_gaussians(
        points,
        config.copies_per_point,
        config.init_spread,
        config.render_scale,
        config.init_opacity,
        supervision.mean_color(),
        isotropic=True,
        random_init=not switches.point_init,
        seed=config.seed,
    )
    alpha_weight = config.alpha_weight if supervision.alphas is not None else 0.0
    plain = FitWeights(alpha=alpha_weight, fft=0.0)
    rates = {"positions": config.first_position_lr, "opacity_logits": config.opacity_lr, "color_logits": config.color_lr}
    losses, frame_of_step = [], []

    history = fit(
        gaussians,
        make_optimizer(gaussians, rates),
        supervision.targets(0, config.view_weight),
        config.first_frame_iterations,
        lambda _: plain,
    )
    losses += history
    frame_of_step += [0] * len(history)
    if on_frame is not None:
        on_frame(0)

    scale = pbf_solver.world_scale(gaussians.positions.detach().numpy(), pbf_config)
    dt = pbf_config.dt
    lo, hi = pbf_config.buoyancy_min, pbf_config.buoyancy_max
    raw_buoyancy = buoyancy_to_unconstrained(torch.tensor(lo + config.buoyancy_init * (hi - lo)), pbf_config)
    raw_buoyancy = raw_buoyancy.clone().requires_grad_(True)
    up = torch.tensor([0.0, 1.0, 0.0])

    positions = [gaussians.positions.detach().numpy().copy()]
    velocities = [np.zeros_like(positions[0])]
    pbf_velocity = np.zeros_like(positions[0])  # PBF units / s (a PBF step of dt s per video frame)
    buoyancy_trace = [float(buoyancy_from_unconstrained(raw_buoyancy.detach(), pbf_config))]

    future_config = replace(pbf_config, unilateral=FUTURE_UNILATERAL, gas_drag=FUTURE_GAS_DRAG)
    future_start = np.zeros_like(positions[0])
    for t in range(1, total_frames):
        if t == supervision.frames:
            across = flow_velocity(positions[-1], supervision.images, supervision.c2w, supervision.K, t - 1, FLOW_LAGS)
            pbf_velocity = _across_sight(across * scale / dt, positions[-1], supervision.c2w[t - 1])
        if t == supervision.frames:
            future_start = pbf_velocity * dt / scale * fps  # PBF units / s -> world units per frame -> per second
        b0 = float(buoyancy_from_unconstrained(raw_buoyancy.detach(), pbf_config))
        predicted, predicted_velocity = step(
            positions[-1] * scale, pbf_velocity, b0, pbf_config if t < supervision.frames else future_config
        )
        if t < supervision.frames:
            base = torch.as_tensor(predicted / scale, dtype=torch.float32)
            correction = torch.zeros_like(base, requires_grad=True)
            nbrs = neighbours(predicted, pbf_config.kernel_radius, pbf_config.max_neighbours)

            def place() -> None:
                b = buoyancy_from_unconstrained(raw_buoyancy, pbf_config)
                gaussians.positions = base + ((b - b0) * dt * dt / scale) * up + correction

            def extra() -> torch.Tensor:
                return config.density_weight * density_loss(gaussians.positions * scale, nbrs, pbf_config)

            optimizer = make_optimizer(
                gaussians,
                {"opacity_logits": config.opacity_lr, "color_logits": config.color_lr},
                extra=[{"params": [correction], "lr": config.position_lr}, {"params": [raw_buoyancy], "lr": config.buoyancy_lr}],
            )

            history = fit(
                gaussians,
                optimizer,
                supervision.targets(t, config.view_weight),
                config.iterations_per_frame,
                lambda _: plain,
                extra,
                prepare=place,
            )
            place()
            current = gaussians.positions.detach().numpy().copy()
            gaussians.positions = torch.as_tensor(current)
            losses += history
            frame_of_step += [t] * len(history)
            buoyancy_trace.append(float(buoyancy_from_unconstrained(raw_buoyancy.detach(), pbf_config)))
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
        future_start_velocity=future_start.astype(np.float32),
        buoyancy=buoyancy_trace[-1],
        buoyancy_per_frame=np.asarray(buoyancy_trace, np.float32),
        world_scale=float(scale),
        render_scale=float(config.render_scale * spacing),
        kernel_radius=float(pbf_config.kernel_radius / scale),
        losses=np.asarray(losses, np.float32),
        frame_of_step=np.asarray(frame_of_step, np.int32),
    )
