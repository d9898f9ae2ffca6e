"""Position-based fluids: the taichi step against the numpy reference, and physical properties."""

import numpy as np
import pytest
import torch

from wildsmoke.core.taichi_runtime import init
from wildsmoke.particles.pbf.neighbours import VELOCITY_WEIGHT_FLOOR, neighbours
from wildsmoke.particles.pbf.solver import (
    PBFConfig,
    buoyancy_from_alpha,
    buoyancy_from_unconstrained,
    buoyancy_to_unconstrained,
    density_loss,
    density_torch,
    kernel_interpolate,
    mean_density,
    poly6_coefficient,
    poly6_peak,
    step,
    step_reference,
    visual_velocity,
    world_scale,
)

init(2)

CFG = PBFConfig()
# Tolerances of the taichi step (float32) against the numpy reference (float64): positions of
# ~10 PBF units carry ~1e-6 float32 rounding, each correction sums ~80 terms over 10 Jacobi
# iterations; measured differences are below 1e-5 (the FluidNexus step amplifies a 1e-6 input
# perturbation about 70x on this cloud). Velocities are differences / dt (x30). Textbook PBF with
# the bilateral constraint is compared in its unilateral form only: on a cloud with a sparse halo
# it amplifies a 1e-6 input perturbation to 1e-2 .. 1 PBF units in one step (measured), so no
# float32 / float64 pair can agree there.
POS_ATOL = 1e-4
VEL_ATOL = POS_ATOL / CFG.dt


def brute_force_neighbours(positions: np.ndarray, radius: float) -> list[np.ndarray]:
    """Per particle, the sorted indices j (itself included) with |x_i - x_j| < radius (float32)."""
    d = positions[:, None, :] - positions[None, :, :]
    within = (d * d).sum(-1) < np.float32(radius) ** 2
    return [np.flatnonzero(row) for row in within]


def rest_cloud(n: int, seed: int = 0, config: PBFConfig = CFG) -> np.ndarray:
    """(n, 3) float32 Gaussian cloud scaled to mean rest density, centred at the origin."""
    pts = np.random.default_rng(seed).normal(size=(n, 3)).astype(np.float32)
    return (pts * world_scale(pts, config)).astype(np.float32)


def densities(x: np.ndarray, config: PBFConfig = CFG) -> np.ndarray:
    nb = neighbours(x, config.kernel_radius, config.max_neighbours)
    return density_torch(torch.from_numpy(x).double(), nb, config).numpy()


@pytest.mark.parametrize(
    "config",
    [
        CFG,
        PBFConfig(constraint_averaging=False, unilateral=True),
        PBFConfig(unilateral=True, gas_drag=10.0),
    ],
    ids=["fluidnexus", "textbook", "unilateral"],
)
def test_step_matches_reference(config):
    x = rest_cloud(200, seed=1)
    assert max(len(b) for b in brute_force_neighbours(x, config.kernel_radius)) < config.max_neighbours
    v = np.random.default_rng(2).normal(scale=3.0, size=x.shape).astype(np.float32)
    for _ in range(3):
        xt, vt = step(x, v, 5.0, config)
        xr, vr = step_reference(x, v, 5.0, config)
        assert xt.dtype == np.float32 and vt.dtype == np.float32 and xt.shape == x.shape
        np.testing.assert_allclose(xt, xr, atol=POS_ATOL, rtol=0)
        np.testing.assert_allclose(vt, vr, atol=VEL_ATOL, rtol=0)
        x, v = xr, vr


def test_neighbours_match_brute_force():
    rng = np.random.default_rng(3)
    x = rng.uniform(-6, 6, size=(300, 3)).astype(np.float32)
    x[10:14] = x[5]  # coincident particles
    nb = neighbours(x, 2.0, 100)
    assert nb.shape == (300, 100) and nb.dtype == np.int32
    for i, expected in enumerate(brute_force_neighbours(x, 2.0)):
        row = nb[i]
        assert row[0] == i
        found = row[row >= 0]
        assert np.all(row[len(found) :] == -1), "padding must follow the entries"
        np.testing.assert_array_equal(np.sort(found), expected)
    assert set(nb[5][nb[5] >= 0]) >= {5, 10, 11, 12, 13}


def test_neighbours_truncate_at_max():
    x = np.zeros((150, 3), np.float32)
    nb = neighbours(x, 2.0, 100)
    assert np.all(nb >= 0) and np.all(nb[:, 0] == np.arange(150))
    assert all(len(set(row)) == 100 for row in nb), "no duplicates"
    assert neighbours(np.zeros((0, 3), np.float32), 2.0, 7).shape == (0, 7)


def test_compressed_cloud_relaxes_towards_rest_density():
    x = rest_cloud(400, seed=4) * np.float32(0.6)
    v = np.zeros_like(x)

    def compression(x):
        return float(np.clip(densities(x) / CFG.rest_density - 1.0, 0.0, None).mean())

    errors = [compression(x)]
    for _ in range(10):
        x, v = step(x, v, 0.0, CFG)
        errors.append(compression(x))
    assert np.all(np.isfinite(x))
    assert errors[0] > 0.5, f"the test cloud must start compressed, got {errors[0]:.3f}"
    assert errors[-1] < 0.5 * errors[0], errors
    assert np.all(np.diff(errors[:4]) < 0), errors


def test_buoyancy_lifts_the_centroid():
    x0 = rest_cloud(300, seed=5)
    steps, b = 5, 9.8

    def centroid_shift(buoyancy):
        x, v = x0, np.zeros_like(x0)
        for _ in range(steps):
            x, v = step(x, v, buoyancy, CFG)
        return x.mean(0) - x0.mean(0)

    lifted, still = centroid_shift(b), centroid_shift(0.0)
    # Constraint averaging does not conserve momentum, so an uneven cloud drifts a little by
    # itself (`still`); buoyancy adds the free rise, less the gas drag on the sparse surface.
    free_rise = b * CFG.dt**2 * steps * (steps + 1) / 2  # x_n - x_0 under the buoyancy alone
    extra = lifted - still
    assert lifted[1] > 0
    assert 0.5 * free_rise < extra[1] < 1.1 * free_rise, (extra, free_rise)
    assert np.abs(extra[[0, 2]]).max() < 0.05 * free_rise, extra


def test_coincident_particles_stay_finite():
    x = rest_cloud(200, seed=6)
    x[20:25] = x[3]
    x[40:43] = x[7]
    v = np.zeros_like(x)
    for _ in range(3):
        x, v = step(x, v, 5.0, CFG)
        assert np.all(np.isfinite(x)) and np.all(np.isfinite(v))
    xr, vr = step_reference(x, v, 5.0, CFG)
    assert np.all(np.isfinite(xr)) and np.all(np.isfinite(vr))
    # Every particle at one point: no direction to push apart, still finite.
    same = np.ones((50, 3), np.float32)
    xs, vs = step(same, np.zeros_like(same), 5.0, CFG)
    assert np.all(np.isfinite(xs)) and np.all(np.isfinite(vs))


def test_density_loss_gradients_finite_with_coincident_particles():
    x = rest_cloud(120, seed=7)
    x[10:14] = x[0]
    nb = neighbours(x, CFG.kernel_radius, CFG.max_neighbours)
    pos = torch.from_numpy(x).requires_grad_(True)
    for one_sided in (False, True):
        pos.grad = None
        loss = density_loss(pos, torch.from_numpy(nb).long(), CFG, one_sided=one_sided)
        loss.backward()
        assert torch.isfinite(loss) and torch.isfinite(pos.grad).all()
    assert pos.grad.abs().sum() > 0


def test_density_torch_gradcheck_and_known_answer():
    x = np.array([[0, 0, 0], [0, 0, 0], [1.0, 0, 0], [0, 1.5, 0], [5, 5, 5]], np.float64)
    nb = neighbours(x.astype(np.float32), CFG.kernel_radius, 8)
    pos = torch.tensor(x, requires_grad=True)
    assert torch.autograd.gradcheck(lambda p: density_torch(p, nb, CFG), (pos,))
    c, h = poly6_coefficient(2.0), 2.0
    w = lambda r: c * (h * h - r * r) ** 3  # noqa: E731
    rho = density_torch(pos, nb, CFG).detach().numpy()
    np.testing.assert_allclose(rho[0], 2 * w(0) + w(1.0) + w(1.5), rtol=1e-12)
    np.testing.assert_allclose(rho[4], w(0), rtol=1e-12)  # alone: itself only
    np.testing.assert_allclose(poly6_peak(h), w(0), rtol=1e-12)


def test_visual_velocity():
    rng = np.random.default_rng(8)
    particles = rng.uniform(-3, 3, size=(400, 3)).astype(np.float32)
    u = np.array([0.3, -1.2, 2.5], np.float32)
    points = rng.uniform(-2, 2, size=(50, 3)).astype(np.float32)
    far = np.array([[100.0, 0, 0]], np.float32)
    out = visual_velocity(np.concatenate([points, far]), particles, np.tile(u, (400, 1)), 1.0)
    np.testing.assert_allclose(out[:50], np.tile(u, (50, 1)), rtol=1e-5)
    assert np.all(out[50] == 0) and np.all(np.isfinite(out))
    # Against the formula, brute force, for random velocities.
    vel = rng.normal(size=(400, 3)).astype(np.float32)
    got = visual_velocity(points, particles, vel, 1.0)
    r2 = ((points[:, None, :].astype(np.float64) - particles[None]) ** 2).sum(-1)
    w = poly6_coefficient(1.0) * np.clip(1.0 - r2, 0, None) ** 3
    want = (w @ vel) / np.maximum(w.sum(1), VELOCITY_WEIGHT_FLOOR)[:, None]
    np.testing.assert_allclose(got, want, atol=1e-5)
    assert visual_velocity(points, particles[:0], vel[:0], 1.0).shape == (50, 3)
    # The weight sum beside it: the formula's sum W, zero far away and with no particles.
    _, weight = kernel_interpolate(np.concatenate([points, far]), particles, vel, 1.0)
    np.testing.assert_allclose(weight[:50], w.sum(1), rtol=1e-4)
    assert weight[50] == 0
    assert np.all(kernel_interpolate(points, particles[:0], vel[:0], 1.0)[1] == 0)


@pytest.mark.parametrize("n, spread", [(120, "normal"), (1000, "uniform")])
def test_world_scale_gives_rest_density(n, spread):
    rng = np.random.default_rng(9)
    pts = (rng.normal(size=(n, 3)) if spread == "normal" else rng.uniform(-0.3, 0.3, size=(n, 3))) + 5.0
    s = world_scale(pts.astype(np.float32), CFG)
    dens = mean_density(((pts - pts.mean(0)) * s).astype(np.float32), CFG)
    assert abs(dens / CFG.rest_density - 1) < 0.05
    with pytest.raises(ValueError, match="out of reach"):
        world_scale(pts[:3].astype(np.float32), CFG)


def test_buoyancy_map_stays_in_range_and_round_trips():
    raw = torch.linspace(-50, 50, 101)
    b = buoyancy_from_unconstrained(raw, CFG)
    assert torch.all(b >= CFG.buoyancy_min) and torch.all(b <= CFG.buoyancy_max)
    values = torch.tensor([0.5, 3.0, 9.8, 14.0])
    back = buoyancy_from_unconstrained(buoyancy_to_unconstrained(values, CFG), CFG)
    torch.testing.assert_close(back, values, rtol=1e-5, atol=1e-5)
    ends = buoyancy_to_unconstrained(torch.tensor([CFG.buoyancy_min, CFG.buoyancy_max, 1e9]), CFG)
    assert torch.isfinite(ends).all()
    raw = torch.zeros((), requires_grad=True)
    buoyancy_from_unconstrained(raw, CFG).backward()
    assert raw.grad > 0
    # FluidNexus's default alpha = -1.5 (force alpha * g, g down) is the top of the range.
    assert buoyancy_from_alpha(-1.5, CFG) == pytest.approx(CFG.buoyancy_max)


def test_config_rejects_bad_values():
    with pytest.raises(ValueError, match="scorr_dq"):
        PBFConfig(scorr_dq=1.0)
    with pytest.raises(ValueError, match="buoyancy_max"):
        PBFConfig(buoyancy_min=5.0, buoyancy_max=1.0)
    with pytest.raises(ValueError, match="non-finite"):
        step(np.full((3, 3), np.nan, np.float32), np.zeros((3, 3), np.float32), 1.0, CFG)
