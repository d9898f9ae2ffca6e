"""Hard cases that must stay numerically stable (docs/hard_cases.md maps every case to its test).

Property-based tests (hypothesis) draw the array inputs of the kernels where a NaN would start:
splat projection and compositing, the haze-model inversion, PBF density and its gradient, an
Eulerian step. Each is drawn in float32 and float64 and includes the corners (zero and
saturated opacity, tiny and huge scales, zero quaternions, points behind the camera, coincident
particles, a background equal to the smoke, CFL far above 1). The properties: finite values,
the documented ranges, and finite gradients under autograd. The long runs (270 PBF frames here,
1,000 simulation steps in test_eulerian) take seconds, so they run with the rest.
"""

import re
import warnings

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from tests.test_splat import intrinsics, look_at_gl
from wildsmoke.clean.extract import light_smoke
from wildsmoke.clean.masks.complete import classify_smoke_type
from wildsmoke.clean.masks.propagate import MaskConfig, propagate_masks, smooth_boundary
from wildsmoke.particles.losses import photometric, ssim_map
from wildsmoke.particles.pbf.neighbours import neighbours
from wildsmoke.particles.pbf.solver import PBFConfig, density_loss, density_torch, poly6_peak, step
from wildsmoke.render.splat.reference import render_reference
from wildsmoke.render.splat.tiles import render
from wildsmoke.render.volume import render_density
from wildsmoke.simulate.eulerian.solver import initial_state, make_setup
from wildsmoke.simulate.eulerian.solver import step as eulerian_step
from wildsmoke.simulate.eulerian.state import Effects, SolverConfig, Sphere

DTYPES = (np.float32, np.float64)
# Each example runs taichi or torch kernels on small inputs: a few dozen draws per property keep
# the module under a minute; the derandomised database-free profile makes a failure reproducible.
PROPERTY = settings(max_examples=25, deadline=None, derandomize=True, database=None, suppress_health_check=[HealthCheck.too_slow])
ROUNDING = 1e-5  # float32 rounding allowed on the documented ranges
SIZE = (20, 16)  # (W, H) px of the rendered images


def floats(low, high):
    return st.floats(low, high, allow_nan=False, allow_infinity=False)


def arrays(dtype, shape, elements):
    """An array drawn in float64 and cast to ``dtype`` (float32 rounds the drawn corners, as a float32 input would)."""
    return hnp.arrays(np.float64, shape, elements=elements).map(lambda a: a.astype(dtype))


def finite(*tensors):
    return all(bool(torch.isfinite(torch.as_tensor(t)).all()) for t in tensors)


# --- splat projection and compositing ---------------------------------------------------------
@st.composite
def gaussians(draw):
    """Up to 12 Gaussians in front of, on and behind a camera at z = 1 looking at the origin."""
    dtype = draw(st.sampled_from(DTYPES))
    n = draw(st.integers(1, 12))
    means = draw(arrays(dtype, (n, 3), elements=floats(-1.5, 1.5)))
    means[:, 2] = draw(arrays(dtype, n, elements=st.sampled_from([0.0, 0.5, 1.0, 1.0 + 1e-7, 1.5, -0.3])))
    log_scales = draw(arrays(dtype, (n, 3), elements=floats(-6.0, 3.0)))  # 1e-6 to 1e3 world units
    quats = draw(arrays(dtype, (n, 4), elements=st.sampled_from([0.0, 1.0, -0.5, 0.3])))  # zeros included
    opacities = draw(arrays(dtype, n, elements=st.sampled_from([0.0, 1e-4, 0.5, 0.999, 1.0])))
    colors = draw(arrays(dtype, n, elements=floats(0.0, 1.0)))
    return [torch.tensor(a) for a in (means, 10.0**log_scales, quats, opacities, colors)]


@PROPERTY
@given(gaussians())
def test_splats_stay_finite_and_in_range_with_finite_gradients(scene):
    width, height = SIZE
    c2w, K = look_at_gl((0.0, 0.0, 1.0))[None], intrinsics(width, height, 1)
    for renderer in (render, render_reference):
        inputs = [t.clone().requires_grad_(True) for t in scene]
        image, alpha = renderer(*inputs, c2w, K, width, height)
        (image.sum() + alpha.sum()).backward()
        assert all(finite(t.grad) for t in inputs), renderer.__name__
        image, alpha = image.detach(), alpha.detach()
        assert finite(image, alpha), renderer.__name__
        assert float(alpha.min()) >= 0.0 and float(alpha.max()) <= 1.0 + ROUNDING
        assert float(image.min()) >= -ROUNDING and bool((image <= alpha * float(scene[4].max()) + ROUNDING).all())


def test_zero_opacity_renders_nothing_with_finite_gradients():
    width, height = SIZE
    n = 5
    inputs = [torch.zeros(n, 3), torch.full((n, 3), 0.05), torch.tensor([[1.0, 0, 0, 0]] * n), torch.zeros(n), torch.ones(n)]
    inputs = [t.requires_grad_(True) for t in inputs]
    image, alpha = render(*inputs, look_at_gl((0.0, 0.0, 1.0))[None], intrinsics(width, height, 1), width, height)
    assert float(image.abs().max()) == 0.0 and float(alpha.abs().max()) == 0.0
    (image.sum() + alpha.sum()).backward()
    assert all(finite(t.grad) for t in inputs)


def test_a_camera_inside_the_smoke_renders_finite_splats_and_volumes():
    """The camera at the centre of a cloud of Gaussians and of a density grid (a drone flying through)."""
    width, height = SIZE
    g = torch.Generator().manual_seed(3)
    means = (torch.rand(200, 3, generator=g) - 0.5) * 0.4 + torch.tensor([0.0, 0.0, 1.0])
    inputs = [means, torch.full((200, 3), 0.03), torch.randn(200, 4, generator=g), torch.full((200,), 0.6), torch.rand(200)]
    inputs = [t.requires_grad_(True) for t in inputs]
    image, alpha = render(*inputs, look_at_gl((0.0, 0.0, 1.0))[None], intrinsics(width, height, 1), width, height)
    assert finite(image, alpha) and float(alpha.max()) <= 1.0 and float(alpha.max()) > 0.1
    (image.sum() + alpha.sum()).backward()
    assert all(finite(t.grad) for t in inputs)
    density = np.ones((16, 16, 16), np.float32)
    c2w = look_at_gl((0.0, 0.0, 0.0), target=(0.0, 0.0, -1.0)).numpy().astype(np.float64)
    smoke, volume_alpha = render_density(
        density, np.full(3, -0.8), 0.1, 5.0, c2w, intrinsics(width, height, 1)[0].numpy(), height, width
    )
    assert np.isfinite(smoke).all() and np.isfinite(volume_alpha).all()
    assert volume_alpha.min() > 0.5 and volume_alpha.max() <= 1.0 and smoke.min() >= 0.0


# --- haze-model inversion ---------------------------------------------------------------------
@st.composite
def hazy_frames(draw):
    """Frames and clean backgrounds with saturated, black, equal and smoke-coloured pixels."""
    dtype = draw(st.sampled_from(DTYPES))
    shape = (2, 6, 7, 3)
    grey = draw(st.sampled_from([0.0, 0.5, 0.8, 1.0]))
    pixel = st.sampled_from([0.0, 1.0, grey, min(grey + 1e-7, 1.0)]) | floats(0.0, 1.0)
    frames = draw(arrays(dtype, shape, elements=pixel))
    background = draw(st.sampled_from(["drawn", "equal", "smoke coloured"]))
    clean = {
        "drawn": lambda: draw(arrays(dtype, shape, elements=pixel)),
        "equal": lambda: frames.copy(),
        "smoke coloured": lambda: np.full(shape, grey, dtype),
    }[background]()
    masks = draw(arrays(dtype, shape[:3], elements=st.sampled_from([0.0, 0.3, 1.0])))
    return frames, clean, grey, masks, draw(st.sampled_from([0.0, 0.1, 1e6])), draw(st.sampled_from([0.0, 1.5]))


@PROPERTY
@given(hazy_frames())
def test_the_haze_inversion_is_finite_and_in_range(case):
    frames, clean, grey, masks, colour_prior, window = case
    radiance, opacity = light_smoke(frames, clean, grey, masks, colour_prior, window)
    assert np.isfinite(radiance).all() and np.isfinite(opacity).all()
    assert opacity.min() >= 0.0 and opacity.max() <= 1.0
    assert radiance.min() >= 0.0 and (radiance <= opacity + ROUNDING).all()
    assert (opacity[masks == 0] == 0).all() and (radiance[masks == 0] == 0).all()


def test_smoke_the_colour_of_its_background_gives_well_formed_masks():
    """Grey smoke on a grey wall of the same shade: nothing to track, and nothing to divide by."""
    frames = np.full((6, 24, 32, 3), 0.8, np.float32)
    frames += np.random.default_rng(2).normal(scale=1e-3, size=frames.shape).astype(np.float32)  # sensor noise only
    reference = np.zeros((24, 32), bool)
    reference[8:18, 10:22] = True
    config = MaskConfig()
    masks = propagate_masks(np.clip(frames, 0.0, 1.0), reference, 2, config)
    assert masks.shape == (6, 24, 32) and masks.dtype == bool and (masks[2] == reference).all()
    soft = smooth_boundary(masks, 2.0)
    assert np.isfinite(soft).all() and soft.min() >= 0.0 and soft.max() <= 1.0
    classify_smoke_type(frames, soft, config)  # decides without dividing by the zero contrast


def test_smoothing_an_empty_or_a_full_mask_keeps_it():
    empty, full = np.zeros((2, 9, 11), bool), np.ones((2, 9, 11), bool)
    assert (smooth_boundary(empty, 2.0) == 0.0).all() and (smooth_boundary(full, 2.0) == 1.0).all()


# --- PBF density and its gradient -------------------------------------------------------------
@st.composite
def particle_clouds(draw):
    """Particles on a coarse lattice (so many coincide exactly) plus a few far away."""
    dtype = draw(st.sampled_from(DTYPES))
    n = draw(st.integers(1, 40))
    lattice = draw(hnp.arrays(np.int64, (n, 3), elements=st.integers(-2, 2)))
    spacing = draw(st.sampled_from([0.0, 0.25, 1.0, 3.0]))  # 0: all coincident
    return (lattice * spacing).astype(dtype)


@PROPERTY
@given(particle_clouds())
def test_pbf_density_and_its_loss_gradient_stay_finite(points):
    config = PBFConfig()
    nbrs = neighbours(points.astype(np.float32), config.kernel_radius, config.max_neighbours)
    positions = torch.tensor(points, requires_grad=True)
    rho = density_torch(positions, nbrs, config)
    assert finite(rho) and float(rho.min()) >= poly6_peak(config.kernel_radius) * (1 - ROUNDING)  # itself at least
    density_loss(positions, nbrs, config).backward()
    assert finite(positions.grad)


@pytest.mark.parametrize("speed", [0.0, 1e2, 1e4])
def test_pbf_step_with_coincident_or_exploding_particles_stays_finite(speed):
    """Coincident particles (zero distance) and particles thrown apart at up to 1e4 units / s."""
    rng = np.random.default_rng(5)
    positions = np.repeat(rng.normal(size=(10, 3)).astype(np.float32), 8, axis=0)  # 8 coincident copies each
    velocities = (rng.normal(size=positions.shape) * speed).astype(np.float32)
    for _ in range(5):
        positions, velocities = step(positions, velocities, 1.0, PBFConfig())
        assert np.isfinite(positions).all() and np.isfinite(velocities).all()


def test_270_pbf_frames_stay_finite_and_bounded():
    """A paper-length clip: a plume of 500 particles stepped 270 frames under the largest buoyancy."""
    config = PBFConfig()
    rng = np.random.default_rng(7)
    positions = rng.normal(scale=2.0, size=(500, 3)).astype(np.float32)
    velocities = np.zeros_like(positions)
    for _ in range(270):
        positions, velocities = step(positions, velocities, config.buoyancy_max, config)
    assert np.isfinite(positions).all() and np.isfinite(velocities).all()
    rise_bound = 0.5 * config.buoyancy_max * (270 * config.dt) ** 2  # the buoyancy alone, no drag, for the whole clip
    start_bound = 10.0  # the initial plume's extent: 5 standard deviations of 2 units
    pressure_bound = 100.0  # what the density constraint may push particles apart on top (PBF units)
    assert np.abs(positions).max() <= rise_bound + start_bound + pressure_bound


# --- an Eulerian step ---------------------------------------------------------------------------
@st.composite
def smoke_states(draw):
    """Density and velocity on 8^3 grids, speeds up to 40 cells a step (CFL far above 1), walls or open sides, an obstacle."""
    dtype = draw(st.sampled_from(DTYPES))
    shape = (8, 8, 8)
    density = draw(arrays(dtype, shape, elements=st.sampled_from([0.0, 0.0, 0.5, 1.0, 3.0])))
    speed = draw(st.sampled_from([0.0, 1.0, 40.0]))
    velocity = draw(arrays(dtype, shape + (3,), elements=floats(-1.0, 1.0))) * speed
    obstacle = draw(st.sampled_from([None, Sphere((4.0, 4.0, 4.0), 2.5), Sphere((0.5, 4.0, 4.0), 3.0)]))
    effects = Effects(buoyancy=draw(st.sampled_from([0.0, 5.0])), reference_density=0.0, obstacle=obstacle)
    return density, velocity, effects, draw(st.sampled_from(["open", "closed"]))


@PROPERTY
@given(smoke_states())
def test_an_eulerian_step_stays_finite_and_bounded(case):
    density, velocity, effects, boundary = case
    setup = make_setup(density.shape, effects, SolverConfig(boundary=boundary, max_cfl=1.0))
    state = initial_state(density, velocity, setup)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # CFL beyond MAX_SUBSTEPS warns, and must still stay finite
        state = eulerian_step(state, 1.0, setup)
    for field in (state.density, state.u, state.v, state.w, state.pressure):
        assert finite(field)
    assert float(state.density.min()) >= -ROUNDING
    if boundary == "closed":  # open sides let the edge's smoke flow in (zero-gradient ghost cells)
        assert float(state.density.sum()) <= float(density.sum()) * (1 + 1e-4) + ROUNDING  # nothing made from nothing
    if effects.obstacle is not None:
        assert float(state.density[setup.solid.bool()].abs().max()) == 0.0


def test_an_obstacle_covering_the_source_empties_it_and_stays_finite():
    shape = (10, 10, 10)
    density = np.zeros(shape, np.float32)
    density[3:7, 1:4, 3:7] = 1.0  # the source, at the bottom
    effects = Effects(buoyancy=3.0, reference_density=0.0, obstacle=Sphere((5.0, 2.5, 5.0), 3.5))
    setup = make_setup(shape, effects, SolverConfig(boundary="closed"))
    state = initial_state(density, np.zeros(shape + (3,), np.float32), setup)
    for _ in range(20):
        state = eulerian_step(state, 0.1, setup)
    assert finite(state.density, state.u, state.v, state.w)
    assert float(state.density[setup.solid.bool()].abs().max()) == 0.0 and float(state.density.min()) >= -ROUNDING


# --- photometric losses -------------------------------------------------------------------------
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("target", ["constant", "equal", "random"])
def test_photometric_loss_and_ssim_gradients_are_finite_on_flat_images(dtype, target):
    """SSIM divides by the local variances: flat (zero-variance) and identical images are its hard cases."""
    render_image = torch.full((2, 12, 12), 0.5, dtype=dtype, requires_grad=True)
    other = {
        "constant": torch.zeros(2, 12, 12, dtype=dtype),
        "equal": torch.full((2, 12, 12), 0.5, dtype=dtype),
        "random": torch.rand(2, 12, 12, dtype=dtype, generator=torch.Generator().manual_seed(0)),
    }[target]
    ssim = ssim_map(render_image, other)
    assert finite(ssim) and float(ssim.max()) <= 1.0 + ROUNDING
    photometric(render_image, other).backward()
    assert finite(render_image.grad)


def test_every_test_the_hard_case_list_names_exists():
    from tests.conftest import REPO

    named = re.findall(r"\b(test_\w+)::(test_\w+)", (REPO / "docs" / "hard_cases.md").read_text())
    assert named  # the list names its tests as module::test
    sources = {module: (REPO / "tests" / f"{module}.py").read_text() for module, _ in named}
    missing = [f"{module}::{test}" for module, test in named if f"def {test}(" not in sources[module]]
    assert not missing, missing
