"""Our solver against PhiFlow (a test-only dependency) with the same scheme: tests/phiflow_scheme.py.

bench/measure_simulation.py runs the acceptance sizes (32^3 and 64^3, 50 steps); this runs a
small box so that the comparison stays in every test run.
"""

import warnings

import numpy as np
import pytest

from tests import phiflow_scheme  # phiflow is a test extra (pip install -e ".[test]"): missing, this fails
from wildsmoke.core import taichi_runtime
from wildsmoke.simulate.eulerian.solver import initial_state, make_setup, simulate
from wildsmoke.simulate.eulerian.state import Effects, SolverConfig


@pytest.fixture(scope="module", autouse=True)
def _taichi():
    taichi_runtime.init(1)


def _case(n: int):
    x = np.stack(np.meshgrid(*[np.arange(n) + 0.5] * 3, indexing="ij"), axis=-1)
    density = np.exp(-((x - [n / 2, 0.35 * n, n / 2]) ** 2).sum(-1) / (2 * (n / 8) ** 2)).astype(np.float32)
    r = x - n / 2
    envelope = np.exp(-(r**2).sum(-1) / (2 * (n / 4) ** 2))[..., None]
    velocity = (np.stack([-r[..., 1], r[..., 0], np.zeros_like(r[..., 0])], -1) * (2.0 / n) * envelope).astype(np.float32)
    config = SolverConfig(
        boundary="closed",
        limiter="clamp",
        velocity_advection="semi_lagrangian",
        cg_rel_tol=1e-5,
        cg_abs_tol=1e-6,
        max_cfl=1e9,
        conserve_mass=False,
    )
    setup = make_setup(density.shape, Effects(buoyancy=0.05, reference_density=1.0), config)
    return initial_state(density, velocity, setup), setup


def _both(n: int, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Density (steps+1, n, n, n) from our solver and from PhiFlow, from the same start."""
    state, setup = _case(n)
    faces = [q.numpy().copy() for q in (state.u, state.v, state.w)]
    ours = simulate(state, setup, steps, 1.0)[0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # PhiFlow's rank-deficiency notice for the closed box
        reference = phiflow_scheme.run(state.density.numpy(), *faces, steps, 1.0, 0.05, 1.0, 1e-5, 1e-6)
    return ours, reference


def test_one_step_matches_phiflow_to_rounding():
    ours, reference = _both(12, 2)
    assert np.abs(ours[1] - reference[1]).max() < 1e-5
    assert np.abs(ours[2] - reference[2]).max() < 1e-3  # the second step sees each code's CG answer


def test_twenty_steps_agree_within_five_percent():
    ours, reference = _both(16, 20)
    difference = np.linalg.norm(ours[-1] - reference[-1]) / np.linalg.norm(reference[-1])
    assert difference < 0.05
