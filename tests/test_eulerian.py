"""The taichi smoke solver against its numpy reference, and the properties a simulator must keep."""

import math
import warnings

import numpy as np
import pytest
import torch

from wildsmoke.core import taichi_runtime
from wildsmoke.simulate.eulerian import pressure as eulerian_pressure
from wildsmoke.simulate.eulerian import reference as R
from wildsmoke.simulate.eulerian.advection import advect, close_walls
from wildsmoke.simulate.eulerian.forces import apply_forces, apply_obstacle, sphere_mask
from wildsmoke.simulate.eulerian.pressure import Projection, project
from wildsmoke.simulate.eulerian.solver import boundary_outflow, initial_state, make_setup, step
from wildsmoke.simulate.eulerian.state import BOUNDARIES, LIMITERS, PRECONDITIONERS, Effects, SmokeState, SolverConfig, Sphere

SHAPE = (7, 6, 5)
# float32 kernels against the float64 reference: a few ulps of values of order 1 per operation.
ATOL = 2e-5


@pytest.fixture(scope="module", autouse=True)
def _taichi():
    taichi_runtime.init(1)


def _random_state(seed: int, shape=SHAPE, speed: float = 2.0):
    rng = np.random.default_rng(seed)
    density = rng.random(shape).astype(np.float32)
    u = (speed * rng.standard_normal((shape[0] + 1, shape[1], shape[2]))).astype(np.float32)
    v = (speed * rng.standard_normal((shape[0], shape[1] + 1, shape[2]))).astype(np.float32)
    w = (speed * rng.standard_normal((shape[0], shape[1], shape[2] + 1))).astype(np.float32)
    return density, u, v, w


def _state(density, u, v, w) -> SmokeState:
    t = lambda a: torch.as_tensor(np.ascontiguousarray(a, dtype=np.float32))  # noqa: E731
    return SmokeState(density=t(density), u=t(u), v=t(v), w=t(w), pressure=torch.zeros(density.shape))


def _arrays(state: SmokeState):
    return tuple(q.numpy() for q in (state.density, state.u, state.v, state.w))


@pytest.mark.parametrize("boundary", BOUNDARIES)
@pytest.mark.parametrize("advection,limiter", [("maccormack", "revert"), ("maccormack", "clamp"), ("semi_lagrangian", "revert")])
def test_advection_matches_reference(boundary, advection, limiter):
    arrays = _random_state(1)
    config = SolverConfig(boundary=boundary, advection=advection, velocity_advection=advection, limiter=limiter)
    ours = _arrays(advect(_state(*arrays), 0.7, config))
    reference = R.advect(*[a.astype(np.float64) for a in arrays], 0.7, boundary, advection, limiter)
    for name, a, b in zip(("density", "u", "v", "w"), ours, reference):
        np.testing.assert_allclose(a, b, atol=ATOL, err_msg=name)


def test_closed_walls_hold_after_forces():
    density, u, v, w = _random_state(9)
    state = _state(density, u, v, w)
    ours = _arrays(close_walls(state))[1:]
    for a, b in zip(ours, R.close_walls(u, v, w)):
        np.testing.assert_allclose(a, b, atol=0)
    effects = Effects(buoyancy=3.0, reference_density=1.0, wind=(2.0, 1.0, -1.0))
    setup = make_setup(SHAPE, effects, SolverConfig(boundary="closed", cg_rel_tol=1e-7, cg_abs_tol=0.0))
    state = step(initial_state(density, np.zeros(SHAPE + (3,), np.float32), setup), 0.3, setup)
    assert "close_walls" in state.stats.operators
    assert float(state.u[[0, -1]].abs().max()) == 0.0 and float(state.v[:, [0, -1]].abs().max()) == 0.0
    assert float(state.w[:, :, [0, -1]].abs().max()) == 0.0
    assert float(eulerian_pressure.divergence(state.u, state.v, state.w).abs().max()) < 1e-4  # no leak left for the mean to hide


def test_maccormack_limiter_keeps_values_in_range():
    arrays = _random_state(2, speed=5.0)
    for limiter in LIMITERS:
        density = _arrays(advect(_state(*arrays), 0.9, SolverConfig(limiter=limiter)))[0]
        assert density.min() >= -1e-6 and density.max() <= arrays[0].max() + 1e-6


def test_forces_match_reference():
    density, u, v, w = _random_state(3)
    sphere = Sphere((3.0, 2.5, 2.0), 2.2)
    effects = Effects(
        buoyancy=4.0, reference_density=0.8, wind=(0.5, 0.0, -0.25), local_wind=(0.0, 1.0, 0.0), local_wind_region=sphere
    )
    state, ran = apply_forces(_state(density, u, v, w), 0.3, effects)
    assert ran == ("buoyancy", "wind", "local_wind")
    ref_v = R.buoyancy(v, density, 0.3, 4.0, 0.8)
    ref_u = R.force(u, 0, 0.3 * 0.5)
    ref_w = R.force(w, 2, 0.3 * -0.25)
    ref_v = R.force(ref_v, 1, 0.3 * 1.0, sphere.centre, sphere.radius)
    for a, b in zip(_arrays(state)[1:], (ref_u, ref_v, ref_w)):
        np.testing.assert_allclose(a, b, atol=ATOL)


@pytest.mark.parametrize("centre", [(3.0, 3.0, 2.5), (0.5, 3.0, 2.5)], ids=["inside", "touching_boundary"])
def test_obstacle_matches_reference(centre):
    arrays = _random_state(4)
    solid = sphere_mask(SHAPE, Sphere(centre, 1.8))
    assert solid.sum() > 0
    ours = _arrays(apply_obstacle(_state(*arrays), solid))
    reference = R.obstacle(*arrays, solid.numpy())
    for a, b in zip(ours, reference):
        np.testing.assert_allclose(a, b, atol=0)


@pytest.mark.parametrize("boundary", BOUNDARIES)
@pytest.mark.parametrize("with_obstacle", [False, True])
def test_projection_matches_exact_solve(boundary, with_obstacle):
    density, u, v, w = _random_state(5)
    if boundary == "closed":  # the walls' own faces carry no flux (step closes them before projecting)
        u[[0, -1]], v[:, [0, -1]], w[:, :, [0, -1]] = 0.0, 0.0, 0.0
    arrays = density, u, v, w
    solid = sphere_mask(SHAPE, Sphere((0.5, 3.0, 2.5), 1.8)) if with_obstacle else None
    state = _state(*arrays)
    if solid is not None:
        state = apply_obstacle(state, solid)
    config = SolverConfig(boundary=boundary, cg_rel_tol=1e-7, cg_abs_tol=0.0)
    projected = project(state, config, solid)
    assert projected.stats.cg_converged and projected.stats.cg_iterations > 0
    ref_u, ref_v, ref_w, _ = R.project(
        *[q.numpy().astype(np.float64) for q in (state.u, state.v, state.w)], boundary, None if solid is None else solid.numpy()
    )
    for a, b in zip(_arrays(projected)[1:], (ref_u, ref_v, ref_w)):
        np.testing.assert_allclose(a, b, atol=1e-4)
    divergence = np.diff(ref_u, axis=0) + np.diff(ref_v, axis=1) + np.diff(ref_w, axis=2)
    ours = projected.u.numpy(), projected.v.numpy(), projected.w.numpy()
    ours_div = np.diff(ours[0], axis=0) + np.diff(ours[1], axis=1) + np.diff(ours[2], axis=2)
    fluid = np.ones(SHAPE, bool) if solid is None else ~solid.numpy().astype(bool)
    assert np.abs(divergence[fluid]).max() < 1e-8
    assert np.abs(ours_div[fluid]).max() < 1e-4


def test_projection_warm_start_needs_fewer_iterations():
    arrays = _random_state(6, shape=(16, 16, 16))
    config = SolverConfig(boundary="closed")
    cold = project(_state(*arrays), config)
    warm_state = SmokeState(*[torch.as_tensor(a) for a in arrays], pressure=cold.pressure.clone())
    warm = project(warm_state, config)
    assert warm.stats.cg_iterations < cold.stats.cg_iterations // 4


@pytest.mark.parametrize(
    "effects,expected",
    [
        (Effects(), ("advect", "conserve_mass", "project")),
        (Effects(buoyancy=1.0), ("advect", "conserve_mass", "buoyancy", "project")),
        (Effects(wind=(5.0, 0.0, 0.0)), ("advect", "conserve_mass", "wind", "project")),
        (
            Effects(local_wind=(5.0, 0.0, 0.0), local_wind_region=Sphere((4, 4, 4), 3)),
            ("advect", "conserve_mass", "local_wind", "project"),
        ),
        (Effects(obstacle=Sphere((4, 4, 4), 2)), ("advect", "conserve_mass", "obstacle", "project")),
    ],
    ids=["nothing", "buoyancy", "wind", "local_wind", "obstacle"],
)
def test_only_the_listed_effects_run(effects, expected):
    setup = make_setup((8, 8, 8), effects, SolverConfig())
    assert (setup.solid is None) == (effects.obstacle is None)
    state = initial_state(np.zeros((8, 8, 8), np.float32), np.zeros((8, 8, 8, 3), np.float32), setup)
    assert step(state, 0.1, setup).stats.operators == expected


def _blob(shape, centre, width):
    x = np.stack(np.meshgrid(*[np.arange(n) + 0.5 for n in shape], indexing="ij"), axis=-1)
    return np.exp(-((x - np.array(centre)) ** 2).sum(-1) / (2 * width**2)).astype(np.float32)


def test_still_air_and_constant_density_stay_put():
    setup = make_setup((8, 8, 8), Effects(), SolverConfig(boundary="closed"))
    state = initial_state(np.full((8, 8, 8), 0.5, np.float32), np.zeros((8, 8, 8, 3), np.float32), setup)
    for _ in range(5):
        state = step(state, 0.5, setup)
    np.testing.assert_allclose(state.density.numpy(), 0.5, atol=1e-6)
    assert float(state.u.abs().max()) == 0.0


def test_uniform_flow_carries_a_blob():
    shape = (24, 12, 12)
    density = _blob(shape, (8, 6, 6), 1.5)
    velocity = np.zeros(shape + (3,), np.float32)
    velocity[..., 0] = 2.0
    setup = make_setup(shape, Effects(), SolverConfig(boundary="open"))
    state = initial_state(density, velocity, setup)
    for _ in range(10):
        state = step(state, 0.25, setup)
    moved = state.density.numpy()
    x = np.arange(shape[0]) + 0.5
    centre = (moved.sum(axis=(1, 2)) * x).sum() / moved.sum()
    assert abs(centre - 13.0) < 0.3  # 8 + 2 cells/s * 2.5 s


def test_buoyancy_lifts_the_smoke_and_wind_pushes_it():
    shape = (16, 16, 16)
    density = _blob(shape, (8, 5, 8), 2.0)
    still = np.zeros(shape + (3,), np.float32)
    effects = Effects(buoyancy=4.0, reference_density=float(density.max()), wind=(3.0, 0.0, 0.0))
    setup = make_setup(shape, effects, SolverConfig(boundary="open"))
    state = initial_state(density, still, setup)
    for _ in range(10):
        state = step(state, 0.2, setup)
    d = state.density.numpy()
    grid = np.stack(np.meshgrid(*[np.arange(n) + 0.5 for n in shape], indexing="ij"), axis=-1)
    centre = (grid * d[..., None]).sum(axis=(0, 1, 2)) / d.sum()
    assert centre[1] > 6.0 and centre[0] > 9.0


def _noisy_swirl(shape, seed=7):
    """A sparse, noisy density (like an asset's sum of small Gaussians) in a swirl, cells / s."""
    rng = np.random.default_rng(seed)
    density = _blob(shape, (12, 10, 12), 3.0) * rng.random(shape).astype(np.float32) ** 4
    x = np.stack(np.meshgrid(*[np.arange(n) + 0.5 for n in shape], indexing="ij"), axis=-1) - 12.0
    swirl = np.stack([-x[..., 1], x[..., 0], np.zeros_like(x[..., 0])], axis=-1).astype(np.float32) * 0.3
    return density, swirl


@pytest.mark.parametrize("conserve", [True, False])
def test_mass_in_a_closed_box(conserve):
    """The raw schemes drift on a noisy field; with the correction the mass holds to rounding."""
    density, swirl = _noisy_swirl((24, 24, 24))
    setup = make_setup(density.shape, Effects(), SolverConfig(boundary="closed", conserve_mass=conserve))
    state = initial_state(density, swirl, setup)
    mass = float(state.density.double().sum())
    for _ in range(30):
        state = step(state, 0.2, setup)
    drift = abs(float(state.density.double().sum()) / mass - 1.0)
    assert (drift < 1e-5) if conserve else (drift > 1e-3)


def test_mass_correction_accounts_for_outflow():
    shape = (16, 8, 8)
    density = _blob(shape, (12, 4, 4), 1.5)
    velocity = np.zeros(shape + (3,), np.float32)
    velocity[..., 0] = 2.0  # towards the open x+ side
    setup = make_setup(
        shape, Effects(), SolverConfig(boundary="open", advection="semi_lagrangian", velocity_advection="semi_lagrangian")
    )
    state = initial_state(density, velocity, setup)
    mass = [float(state.density.double().sum())]
    outflow = 0.0
    for _ in range(4):
        outflow += boundary_outflow(state, 0.5)
        state = step(state, 0.5, setup)
        mass.append(float(state.density.double().sum()))
    assert mass[-1] < 0.9 * mass[0]  # smoke left through the open side
    assert abs(mass[-1] - (mass[0] - outflow)) < 1e-4 * mass[0]


def test_strong_wind_substeps_and_extreme_wind_warns():
    shape = (12, 12, 12)
    velocity = np.zeros(shape + (3,), np.float32)
    velocity[..., 0] = 30.0
    setup = make_setup(shape, Effects(), SolverConfig(boundary="open", max_cfl=1.0))
    state = initial_state(_blob(shape, (6, 6, 6), 2.0), velocity, setup)
    state = step(state, 0.1, setup)
    assert state.stats.cfl > 1.0 and state.stats.substeps == math.ceil(state.stats.cfl)
    with pytest.warns(RuntimeWarning, match="substeps"):
        step(state, 100.0, setup)


def test_long_run_with_a_wall_touching_obstacle_stays_bounded():
    shape = (12, 12, 12)
    density = _blob(shape, (6, 3, 6), 2.0)
    effects = Effects(buoyancy=3.0, reference_density=1.0, wind=(2.0, 0.0, 0.0), obstacle=Sphere((6.0, 8.0, 0.5), 3.0))
    setup = make_setup(shape, effects, SolverConfig(boundary="closed", cg_max_iterations=200))
    state = initial_state(density, np.zeros(shape + (3,), np.float32), setup)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for _ in range(1000):
            state = step(state, 0.1, setup)
    for q in (state.density, state.u, state.v, state.w, state.pressure):
        assert torch.isfinite(q).all()
    assert float(state.density.max()) <= float(density.max()) + 1e-5 and float(state.density.min()) >= -1e-5
    assert float(state.density[setup.solid.bool()].abs().max()) == 0.0


def test_empty_density_field():
    shape = (8, 8, 8)
    setup = make_setup(shape, Effects(buoyancy=2.0, reference_density=0.0), SolverConfig())
    state = initial_state(np.zeros(shape, np.float32), np.zeros(shape + (3,), np.float32), setup)
    for _ in range(3):
        state = step(state, 0.1, setup)
    assert float(state.density.abs().max()) == 0.0 and torch.isfinite(state.v).all()


def test_bad_input_is_named():
    with pytest.raises(ValueError, match="boundary"):
        SolverConfig(boundary="periodic")
    setup = make_setup((4, 4, 4), Effects(), SolverConfig())
    bad = np.zeros((4, 4, 4), np.float32)
    bad[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        initial_state(bad, np.zeros((4, 4, 4, 3), np.float32), setup)
    with pytest.raises(ValueError, match="dt"):
        step(initial_state(np.zeros((4, 4, 4), np.float32), np.zeros((4, 4, 4, 3), np.float32), setup), 0.0, setup)


@pytest.mark.parametrize("boundary", BOUNDARIES)
def test_multigrid_and_jacobi_preconditioners_agree(boundary):
    density, u, v, w = _random_state(8, shape=(20, 17, 12))
    if boundary == "closed":
        u[[0, -1]], v[:, [0, -1]], w[:, :, [0, -1]] = 0.0, 0.0, 0.0
    solid = sphere_mask(density.shape, Sphere((2.0, 8.0, 6.0), 4.0))  # touches the x = 0 wall
    state = apply_obstacle(_state(density, u, v, w), solid)
    results = {}
    for name in PRECONDITIONERS:
        config = SolverConfig(boundary=boundary, preconditioner=name, cg_rel_tol=1e-6, cg_abs_tol=0.0)
        results[name] = project(state, config, solid)
        assert results[name].stats.cg_converged, name
    for a, b in zip(_arrays(results["multigrid"])[1:], _arrays(results["jacobi"])[1:]):
        np.testing.assert_allclose(a, b, atol=1e-4)
    assert results["multigrid"].stats.cg_iterations * 3 < results["jacobi"].stats.cg_iterations


def test_a_grid_too_thin_to_coarsen_falls_back_to_jacobi():
    density, u, v, w = _random_state(10, shape=(1, 40, 40))
    config = SolverConfig(boundary="open", cg_rel_tol=1e-6, cg_abs_tol=0.0)
    projection = Projection.build(density.shape, None, config, torch.device("cpu"))
    assert projection.multigrid is None
    projected = project(_state(density, u, v, w), config, projection=projection)
    assert projected.stats.cg_converged
    assert float(eulerian_pressure.divergence(projected.u, projected.v, projected.w).abs().max()) < 1e-4
