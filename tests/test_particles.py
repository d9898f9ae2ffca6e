"""Physical and visual particle training on a tiny synthetic scene rendered by the renderer itself."""

import os
from dataclasses import replace

import numpy as np
import pytest
import torch

from wildsmoke.io.runlog import set_threads
from wildsmoke.particles.gaussians import Supervision, Switches
from wildsmoke.particles.pbf.solver import PBFConfig, step
from wildsmoke.particles.physical import PhysicalConfig, flow_velocity, train_physical
from wildsmoke.particles.visual import MIN_STRETCH, VisualConfig, axis_stretch, perturbation_offset, train_visual
from wildsmoke.render.splat.tiles import render
from wildsmoke.views.schedule import orbit_pose

SIZE = 32
FRAMES, TRAIN = 5, 4
RISE = 0.01  # world units per frame


def _look_at_origin(azimuth_deg: float) -> np.ndarray:
    c2w = np.eye(4)
    c2w[2, 3] = 1.0  # camera at +z looking along -z at the origin
    return orbit_pose(c2w, np.zeros(3), azimuth_deg)


@pytest.fixture(scope="module")
def scene():
    """A rising cloud of 60 Gaussians seen by a camera orbiting 4 deg a frame, plus 2 views a frame."""
    rng = np.random.default_rng(0)
    centres = rng.normal(0, 0.06, (60, 3)).astype(np.float32)
    K = np.array([[40.0, 0, SIZE / 2], [0, 40.0, SIZE / 2], [0, 0, 1]], np.float32)
    c2w = np.stack([_look_at_origin(4.0 * t) for t in range(FRAMES)]).astype(np.float32)
    view_c2w = np.stack([[_look_at_origin(4.0 * t + a) for a in (-10.0, 20.0)] for t in range(FRAMES)]).astype(np.float32)
    images, alphas, view_images, view_alphas = [], [], [], []
    for t in range(FRAMES):
        means = torch.as_tensor(centres + np.array([0, RISE * t, 0], np.float32))
        args = (
            means,
            torch.full((60, 3), 0.03),
            torch.tensor([[1.0, 0, 0, 0]]).repeat(60, 1),
            torch.full((60,), 0.4),
            torch.full((60,), 0.8),
        )
        im, al = render(*args, torch.as_tensor(c2w[t : t + 1]), torch.as_tensor(K[None]), SIZE, SIZE)
        vim, val = render(*args, torch.as_tensor(view_c2w[t]), torch.as_tensor(np.stack([K, K])), SIZE, SIZE)
        (
            images.append(im[0].numpy()),
            alphas.append(al[0].numpy()),
            view_images.append(vim.numpy()),
            view_alphas.append(val.numpy()),
        )
    sup = Supervision(
        images=np.stack(images)[:TRAIN],
        alphas=np.stack(alphas)[:TRAIN],
        c2w=c2w[:TRAIN],
        K=np.repeat(K[None], TRAIN, 0),
        view_images=np.stack(view_images)[:TRAIN],
        view_alphas=np.stack(view_alphas)[:TRAIN],
        view_c2w=view_c2w[:TRAIN],
        view_weights=np.ones((TRAIN, 2), np.float32),
    )
    return sup, centres[::3].copy()


FAST_PHYSICAL = PhysicalConfig(copies_per_point=3, first_frame_iterations=40, iterations_per_frame=5)
FAST_VISUAL = VisualConfig(copies_per_point=3, first_frame_iterations=60, iterations_per_frame=10, fft_warmup=20)


@pytest.fixture(scope="module")
def physical(scene):
    sup, points = scene
    return train_physical(sup, points, 24.0, FAST_PHYSICAL, PBFConfig(), Switches(), FRAMES)


def test_physical_particles_fit_frame_zero_and_stay_finite(physical):
    assert physical.positions.shape == (FRAMES, 60, 3) and physical.velocities.shape == (FRAMES, 60, 3)
    assert np.isfinite(physical.positions).all() and np.isfinite(physical.velocities).all()
    frame0 = physical.losses[physical.frame_of_step == 0]
    assert frame0[-5:].mean() < 0.8 * frame0[:5].mean()
    config = PBFConfig()
    assert config.buoyancy_min <= physical.buoyancy <= config.buoyancy_max
    assert np.all(physical.velocities[0] == 0)  # frame 0 has no previous frame


def test_visual_particles_fit_then_are_only_advected_in_the_future(scene, physical):
    sup, points = scene
    result = train_visual(sup, points, physical.positions, physical.kernel_radius, FAST_VISUAL, Switches(), FRAMES)
    assert len(result.frames) == FRAMES
    frame0 = result.losses[result.frame_of_step == 0]
    assert frame0[-5:].mean() < 0.6 * frame0[:5].mean()
    last, future = result.frames[TRAIN - 1], result.frames[TRAIN]
    for name in ("colors", "opacities", "rotations"):
        assert np.array_equal(last[name], future[name]), name  # held, never fitted
    assert not np.array_equal(last["positions"], future["positions"])  # moved by the physical particles
    before, after = physical.positions[TRAIN - 1], physical.positions[TRAIN]
    factors = axis_stretch(last["positions"], torch.as_tensor(last["rotations"]), before, after - before, physical.kernel_radius)
    assert np.allclose(future["scales"], last["scales"] * factors, rtol=1e-4)
    assert not np.allclose(factors, 1.0)
    assert set(np.unique(result.frame_of_step)) == set(range(TRAIN))
    for f in result.frames:
        assert all(np.isfinite(v).all() for v in f.values())
        assert np.allclose(np.linalg.norm(f["rotations"], axis=1), 1.0, atol=1e-5)


def _lattice(n: int = 12, spacing: float = 0.1) -> np.ndarray:
    axis = (np.arange(n) - (n - 1) / 2) * spacing
    return np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), axis=-1).reshape(-1, 3)


def test_axis_stretch_follows_the_displacement_field():
    particles = _lattice()
    radius = 0.25
    rng = np.random.default_rng(0)
    inner = rng.uniform(-0.2, 0.2, size=(30, 3))  # well inside the lattice, whose half-width is 0.55
    quats = torch.as_tensor(rng.normal(size=(30, 4)), dtype=torch.float32)
    # a uniform expansion by 10% stretches every axis by 1.1, whatever its direction
    expansion = axis_stretch(inner, quats, particles, 0.1 * particles, radius)
    assert np.allclose(expansion, 1.1, atol=0.01)
    # a translation stretches nothing
    shift = np.broadcast_to(np.array([0.03, -0.02, 0.05]), particles.shape)
    assert np.allclose(axis_stretch(inner, quats, particles, shift, radius), 1.0, atol=1e-5)
    # a vertical stretch of 20%: the unrotated (identity) axes stretch 1, 1.2, 1
    vertical = particles * np.array([0.0, 0.2, 0.0])
    identity = torch.tensor([[1.0, 0.0, 0.0, 0.0]]).repeat(30, 1)
    assert np.allclose(axis_stretch(inner, identity, particles, vertical, radius), [1.0, 1.2, 1.0], atol=0.01)


def test_axis_stretch_ignores_the_jump_between_sparse_particles():
    # Two particles 0.6 apart moving apart, kernel radius 0.25: the field at a Gaussian between
    # them jumps from -0.1 to +0.1 across its x samples, and its y and z samples reach neither.
    particles = np.array([[-0.3, 0.0, 0.0], [0.3, 0.0, 0.0]])
    displacement = np.array([[-0.1, 0.0, 0.0], [0.1, 0.0, 0.0]])
    identity = torch.tensor([[1.0, 0.0, 0.0, 0.0]])
    assert np.allclose(axis_stretch(np.zeros((1, 3)), identity, particles, displacement, 0.25), 1.0)


def test_axis_stretch_hard_cases_are_finite_and_bounded():
    particles = np.zeros((20, 3))  # coincident physical particles
    points = np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [5.0, 5.0, 5.0]])  # on them, beside them, out of reach
    quats = torch.tensor([[0.0, 0.0, 0.0, 0.0], [1e-20, 0.0, 0.0, 0.0], [0.3, -0.2, 0.9, 0.1]])  # zero and tiny quaternions
    folding = -np.ones((20, 3))  # every particle displaced the same: no gradient
    factors = axis_stretch(points, quats, particles, folding, 0.05)
    assert np.isfinite(factors).all() and (factors >= MIN_STRETCH).all()
    assert np.allclose(factors[2], 1.0)  # no particle in reach: no displacement, no stretch
    collapse = -_lattice()  # x -> 0: the field folds every axis onto a point
    assert (axis_stretch(np.zeros((1, 3)), quats[2:], _lattice(), collapse, 0.25) >= MIN_STRETCH).all()


@pytest.mark.parametrize("switches", [Switches(perturbation=False, multiview=False), Switches(point_init=False)])
def test_ablation_switches_run(scene, physical, switches):
    sup, points = scene
    if not switches.multiview:
        sup = Supervision(images=sup.images, alphas=sup.alphas, c2w=sup.c2w, K=sup.K)
    config = VisualConfig(copies_per_point=2, first_frame_iterations=10, iterations_per_frame=2)
    result = train_visual(sup, points, physical.positions, physical.kernel_radius, config, switches, FRAMES)
    assert np.isfinite(result.losses).all() and len(result.frames) == FRAMES


def test_coincident_initial_points_give_finite_particles(scene):
    sup, points = scene
    same = np.repeat(points[:1], 20, axis=0)
    config = PhysicalConfig(copies_per_point=2, first_frame_iterations=5, iterations_per_frame=2)
    result = train_physical(sup, same, 24.0, config, PBFConfig(), Switches(), FRAMES)
    assert np.isfinite(result.positions).all() and np.isfinite(result.losses).all()


def test_perturbation_offset_grows_from_two_to_four():
    config = VisualConfig()
    offsets = [perturbation_offset(t, 56, config) for t in range(56)]
    assert offsets[0] == 2 and offsets[-1] == 4 and offsets == sorted(offsets)


def test_empty_smoke_frames_train_to_finite_faint_particles(scene):
    sup, points = scene
    empty = Supervision(images=np.zeros_like(sup.images), alphas=np.zeros_like(sup.alphas), c2w=sup.c2w, K=sup.K)
    physical = train_physical(
        empty,
        points,
        24.0,
        PhysicalConfig(copies_per_point=2, first_frame_iterations=10, iterations_per_frame=2),
        PBFConfig(),
        Switches(),
        FRAMES,
    )
    visual = train_visual(
        empty,
        points,
        physical.positions,
        physical.kernel_radius,
        VisualConfig(copies_per_point=2, first_frame_iterations=30, iterations_per_frame=2),
        Switches(),
        FRAMES,
    )
    assert np.isfinite(physical.positions).all() and np.isfinite(visual.losses).all()
    assert visual.frames[0]["opacities"].mean() < VisualConfig().init_opacity  # fitting nothing fades the particles


FLOW_SIZE, FLOW_FRAMES = 96, 8
FLOW_VELOCITY = np.array([0.006, 0.009, 0.0], np.float32)  # world units per frame, across the line of sight


def _cloud_frames(velocity: np.ndarray, degrees_per_frame: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A textured cloud moving at ``velocity`` seen by a camera orbiting the origin: images, c2w, K, last positions."""
    rng = np.random.default_rng(3)
    centres = rng.normal(0, 0.08, (80, 3)).astype(np.float32)
    K = np.array([[120.0, 0, FLOW_SIZE / 2], [0, 120.0, FLOW_SIZE / 2], [0, 0, 1]], np.float32)
    c2w = np.stack([_look_at_origin(degrees_per_frame * t) for t in range(FLOW_FRAMES)]).astype(np.float32)
    colours = torch.as_tensor(rng.uniform(0.3, 1.0, 80).astype(np.float32))
    images = []
    for t in range(FLOW_FRAMES):
        means = torch.as_tensor(centres + velocity * t)
        im, _ = render(
            means,
            torch.full((80, 3), 0.025),
            torch.tensor([[1.0, 0, 0, 0]]).repeat(80, 1),
            torch.full((80,), 0.5),
            colours,
            torch.as_tensor(c2w[t : t + 1]),
            torch.as_tensor(K[None]),
            FLOW_SIZE,
            FLOW_SIZE,
        )
        images.append(im[0].numpy())
    return np.stack(images), c2w, np.repeat(K[None], FLOW_FRAMES, 0), centres + velocity * (FLOW_FRAMES - 1)


def test_flow_velocity_recovers_the_smoke_motion_and_not_the_camera_motion():
    images, c2w, K, positions = _cloud_frames(FLOW_VELOCITY, 1.0)
    velocity = flow_velocity(positions, images, c2w, K, FLOW_FRAMES - 1, (3, 4, 5))
    error = np.linalg.norm(velocity - FLOW_VELOCITY, axis=1) / np.linalg.norm(FLOW_VELOCITY)
    assert np.median(error) < 0.3, np.median(error)
    mean = velocity.mean(axis=0)
    assert mean @ FLOW_VELOCITY / (np.linalg.norm(mean) * np.linalg.norm(FLOW_VELOCITY)) > 0.95, mean

    static, c2w, K, positions = _cloud_frames(np.zeros(3, np.float32), 1.0)  # only the camera moves
    still = flow_velocity(positions, static, c2w, K, FLOW_FRAMES - 1, (3, 4, 5))
    assert np.median(np.linalg.norm(still, axis=1)) < 0.25 * np.linalg.norm(FLOW_VELOCITY)


def test_flow_velocity_hard_cases_give_zero_not_nan():
    images, c2w, K, positions = _cloud_frames(FLOW_VELOCITY, 1.0)
    black = flow_velocity(positions, np.zeros_like(images), c2w, K, FLOW_FRAMES - 1, (3, 4))
    assert np.isfinite(black).all() and np.abs(black).max() < 1e-6
    assert np.abs(flow_velocity(positions, images, c2w, K, 0, (3, 4))).max() == 0.0  # no earlier frame
    behind = np.array([[0.0, 0.0, 3.0], [50.0, 0.0, 0.0]], np.float32)  # behind the camera at z = 1; far outside the image
    assert np.abs(flow_velocity(behind, images, c2w, K, FLOW_FRAMES - 1, (3,))).max() == 0.0
    assert flow_velocity(np.zeros((0, 3), np.float32), images, c2w, K, FLOW_FRAMES - 1, (3,)).shape == (0, 3)


def test_future_starts_from_the_flow_across_the_sight_and_steps_one_sided_without_drag(scene, physical):
    """The future's first step starts from the smoke's flow across each particle's line of sight, nothing along it;
    its PBF steps enforce only rho <= rho0 and have no gas drag; the fitted frames use the fitted settings."""
    sup, points = scene
    assert np.isfinite(physical.future_start_velocity).all()
    assert physical.future_start_velocity[:, 1].mean() > 0  # the cloud rises
    sight = physical.positions[TRAIN - 1] - sup.c2w[TRAIN - 1, :3, 3]
    sight /= np.linalg.norm(sight, axis=1, keepdims=True)
    assert np.allclose(np.sum(physical.future_start_velocity * sight, axis=1), 0.0, atol=1e-6)
    assert not np.allclose(physical.future_start_velocity, physical.velocities[TRAIN - 1], atol=1e-3)
    pbf_config, scale = PBFConfig(), physical.world_scale
    x, v = physical.positions[TRAIN - 1] * scale, physical.future_start_velocity / 24.0 * scale / pbf_config.dt
    future, _ = step(x, v, physical.buoyancy, replace(pbf_config, unilateral=True, gas_drag=0.0))
    assert np.allclose(physical.positions[TRAIN], future / scale, atol=1e-5)
    as_fitted, _ = step(x, v, physical.buoyancy, pbf_config)
    assert not np.allclose(physical.positions[TRAIN], as_fitted / scale, atol=1e-5)  # so the line above tests something


def test_the_ablation_table_lists_every_row_in_order_with_the_black_baseline():
    from wildsmoke.particles.ablation import COLUMNS, ROWS, ablation_table

    def scores(psnr, frames=10):
        return {key: {"psnr": psnr, "ssim": 0.5, "frames": frames, "black_psnr": 12.0} for key, _ in COLUMNS}

    rows = [{"row": name, "scores": scores(20.0 + i), "seconds": 3.0} for i, (name, _) in enumerate(ROWS)]
    rows[0]["scores"]["future_novel_view"]["frames"] = 0
    lines = ablation_table(rows, "toy").splitlines()
    body = [line for line in lines if line.startswith("| ") and "---" not in line][1:]
    assert [line.split(" | ")[0].lstrip("| ") for line in body] == [name for name, _ in ROWS]
    assert "24.00 / 0.500" in body[-1] and body[0].endswith("no frames | 3 |")
    assert (
        lines[-1] == "All-black prediction PSNR for scale: novel view 12.00, future, input view 12.00, future, novel view 12.00"
    )
    switches = [switches for _, switches in ROWS]
    assert all(sum(vars(a).values()) + 1 == sum(vars(b).values()) for a, b in zip(switches, switches[1:]))  # one more each row


def test_each_ablation_switch_changes_what_it_should(scene, physical):
    """extraction: smoke or grey frames; multiview: the views or none; point_init: seeds at the points or
    in a cube; perturbation: the visual fit alone, with the same number of steps."""
    from wildsmoke.particles.gaussians import build_supervision, seed_gaussians

    sup, points = scene
    t, h, w = sup.images.shape
    smoke, alpha = sup.images, sup.alphas
    video = np.repeat(np.full((t, h, w, 1), 0.7, np.float32), 3, axis=-1)
    views = {"images": sup.view_images, "alpha": sup.view_alphas, "c2w": sup.view_c2w, "weights": sup.view_weights}
    full = build_supervision(smoke, alpha, video, sup.c2w, sup.K, t, Switches(), views)
    raw = build_supervision(smoke, alpha, video, sup.c2w, sup.K, t, Switches(extraction=False), views)
    single = build_supervision(smoke, alpha, video, sup.c2w, sup.K, t, Switches(multiview=False), views)
    assert np.array_equal(full.images, smoke) and np.array_equal(full.alphas, alpha)
    assert raw.alphas is None and np.allclose(raw.images, 0.7)  # the grey frames, no opacity target
    assert full.view_images is not None and single.view_images is None

    def seeded(random_init):
        gaussians, _ = seed_gaussians(points, 1, 0.0, 0.5, 0.2, 0.5, True, random_init, seed=0)
        return gaussians.positions.detach().numpy()

    nearest = lambda x: np.linalg.norm(x[:, None] - points[None], axis=-1).min(axis=1).mean()  # noqa: E731
    assert nearest(seeded(False)) < 1e-6 < 0.01 < nearest(seeded(True))

    plain = train_visual(
        sup, points, physical.positions, physical.kernel_radius, FAST_VISUAL, Switches(perturbation=False), FRAMES
    )
    perturbed = train_visual(sup, points, physical.positions, physical.kernel_radius, FAST_VISUAL, Switches(), FRAMES)
    assert len(plain.losses) == len(perturbed.losses)
    assert not np.array_equal(plain.frames[TRAIN - 1]["positions"], perturbed.frames[TRAIN - 1]["positions"])


def test_downsized_supervision_is_what_the_smaller_camera_sees(scene):
    # the render of Gaussians a few pixels wide through the scaled K matches the area-averaged image,
    # and better than it shifted by one pixel (K's principal point is scaled with the pixel centres)
    sup, _ = scene
    small = sup.downsized(SIZE // 2)
    assert small.images.shape == (TRAIN, SIZE // 2, SIZE // 2) and small.view_images.shape == (TRAIN, 2, SIZE // 2, SIZE // 2)
    np.testing.assert_allclose(small.K[:, :2], sup.K[:, :2] / 2)
    assert sup.downsized(SIZE) is sup and sup.downsized(4 * SIZE) is sup  # never upscaled
    rng = np.random.default_rng(0)
    centres = torch.as_tensor(rng.normal(0, 0.06, (60, 3)).astype(np.float32))
    args = (
        centres,
        torch.full((60, 3), 0.08),
        torch.tensor([[1.0, 0, 0, 0]]).repeat(60, 1),
        torch.full((60,), 0.4),
        torch.full((60,), 0.8),
    )
    c2w = torch.as_tensor(sup.c2w[:1])
    full, _ = render(*args, c2w, torch.as_tensor(sup.K[:1]), SIZE, SIZE)
    half, _ = render(*args, c2w, torch.as_tensor(small.K[:1]), SIZE // 2, SIZE // 2)
    averaged = Supervision(images=full.numpy(), alphas=None, c2w=sup.c2w[:1], K=sup.K[:1]).downsized(SIZE // 2).images
    error = np.abs(half.numpy() - averaged)
    assert error.max() < 0.1 * float(full.max()) and error.mean() < 0.1 * averaged.mean()
    for shift in (-1, 1):
        assert np.abs(np.roll(half.numpy(), shift, axis=2) - averaged).mean() > 2 * error.mean()
        assert np.abs(np.roll(half.numpy(), shift, axis=1) - averaged).mean() > 2 * error.mean()


def _fit_both(scene, threads: int):
    """Both particle fits on ``threads`` torch threads, as a stage sets them (set_threads); the threads and
    torch's deterministic-algorithms setting and OMP_NUM_THREADS restored after, so later tests run as they would alone."""
    sup, points = scene
    before, deterministic = torch.get_num_threads(), torch.are_deterministic_algorithms_enabled()
    omp = os.environ.get("OMP_NUM_THREADS")
    set_threads(threads)
    try:
        physical = PhysicalConfig(copies_per_point=40, first_frame_iterations=4, iterations_per_frame=2)
        fitted = train_physical(sup, points, 24.0, physical, PBFConfig(), Switches(), FRAMES)
        visual = replace(FAST_VISUAL, copies_per_point=40, first_frame_iterations=4, iterations_per_frame=2)
        looks = train_visual(sup, points, fitted.positions, fitted.kernel_radius, visual, Switches(), FRAMES)
    finally:
        set_threads(before)
        torch.use_deterministic_algorithms(deterministic)
        if omp is None:
            os.environ.pop("OMP_NUM_THREADS")
        else:
            os.environ["OMP_NUM_THREADS"] = omp
    return fitted, looks


def test_the_particle_fits_give_the_same_bits_on_one_and_two_threads(scene):
    """800 particles: the neighbour gathers are large enough for torch to split them over threads."""
    (physical_1, visual_1), (physical_2, visual_2) = _fit_both(scene, 1), _fit_both(scene, 2)
    assert physical_1.positions.shape[1] == 800
    for name in ("positions", "velocities", "losses"):
        assert np.array_equal(getattr(physical_1, name), getattr(physical_2, name)), name
    assert np.array_equal(visual_1.losses, visual_2.losses)
    for one, two in zip(visual_1.frames, visual_2.frames):
        assert all(np.array_equal(one[k], two[k]) for k in one)
