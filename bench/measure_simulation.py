"""Acceptance figures of the smoke simulator, in one run on this machine.

1. Agreement with PhiFlow (tests/phiflow_scheme.py, the same scheme) at 32^3 and 64^3, 50 steps:
   relative L2 difference of the density and each code's mass drift.
2. Mass drift over 200 steps of our default scheme in a closed box without sources, with and
   without its mass correction.
3. Step time at 64^3 against PhiFlow with the same scheme and CG tolerance, and against the
   memory-bandwidth bound (a STREAM-like copy measured in the same run).

    python bench/measure_simulation.py [--out bench/results/simulation.json]
"""

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from wildsmoke.core import taichi_runtime  # noqa: E402
from wildsmoke.io.runlog import set_threads  # noqa: E402
from wildsmoke.simulate.eulerian.solver import initial_state, make_setup, simulate, step  # noqa: E402
from wildsmoke.simulate.eulerian.state import Effects, SolverConfig  # noqa: E402

THREADS = 2
TOLERANCE = 1e-5  # CG relative tolerance, both codes
ABS_TOLERANCE = 1e-6  # CG absolute tolerance, both codes (with 0, PhiFlow's CG diverged on the closed 32^3 box)
DT = 1.0  # seconds per step; velocities in cells / s
BUOYANCY = 0.05  # cells / s^2 at the blob's peak density


def initial_fields(n: int) -> tuple[np.ndarray, np.ndarray]:
    """A Gaussian blob low in the box and a swirl about the z axis (cells / s)."""
    x = np.stack(np.meshgrid(*[np.arange(n) + 0.5] * 3, indexing="ij"), axis=-1)
    density = np.exp(-((x - [n / 2, 0.35 * n, n / 2]) ** 2).sum(-1) / (2 * (n / 8) ** 2)).astype(np.float32)
    r = x - n / 2
    envelope = np.exp(-(r**2).sum(-1) / (2 * (n / 4) ** 2))[..., None]
    velocity = (np.stack([-r[..., 1], r[..., 0], np.zeros_like(r[..., 0])], -1) * (2.0 / n) * envelope).astype(np.float32)
    return density, velocity


def phiflow_config() -> SolverConfig:
    """Our scheme set to PhiFlow's: MacCormack density with clipping, semi-Lagrangian velocity, no substeps."""
    return SolverConfig(
        boundary="closed",
        limiter="clamp",
        velocity_advection="semi_lagrangian",
        cg_rel_tol=TOLERANCE,
        cg_abs_tol=ABS_TOLERANCE,
        max_cfl=1e9,
        conserve_mass=False,
    )


def agreement(n: int, steps: int) -> dict:
    import phiflow_scheme

    density, velocity = initial_fields(n)
    setup = make_setup(density.shape, Effects(buoyancy=BUOYANCY, reference_density=1.0), phiflow_config())
    state = initial_state(density, velocity, setup)
    faces = [q.cpu().numpy().copy() for q in (state.u, state.v, state.w)]
    start = time.perf_counter()
    ours, _, stats = simulate(state, setup, steps, DT)
    ours_s = time.perf_counter() - start
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # PhiFlow's rank-deficiency notice for the closed box
        reference = phiflow_scheme.run(state.density.cpu().numpy(), *faces, steps, DT, BUOYANCY, 1.0, TOLERANCE, ABS_TOLERANCE)
    phi_s = time.perf_counter() - start
    difference = float(np.linalg.norm(ours[-1] - reference[-1]) / np.linalg.norm(reference[-1]))
    restarts = len(phiflow_scheme.COLD_RESTARTS)
    phiflow_scheme.COLD_RESTARTS.clear()
    return {
        "grid": n,
        "steps": steps,
        "density_relative_l2": difference,
        "phiflow_cg_cold_restarts": restarts,
        "mass_drift_ours": float(ours[-1].sum() / ours[0].sum() - 1.0),
        "mass_drift_phiflow": float(reference[-1].sum() / reference[0].sum() - 1.0),
        "max_cfl_ours": float(max(s.cfl for s in stats)),
        "cg_iterations_median_ours": float(np.median([s.cg_iterations for s in stats])),
        "seconds_per_step_ours": ours_s / steps,
        "seconds_per_step_phiflow_float64": phi_s / steps,
    }


def mass_drift(n: int, steps: int) -> dict:
    """Closed box, no sources: the default scheme with and without its mass correction."""
    density, velocity = initial_fields(n)
    out = {}
    for name, effects in (("swirl", Effects()), ("swirl_and_buoyancy", Effects(buoyancy=BUOYANCY, reference_density=1.0))):
        for conserve in (True, False):
            setup = make_setup(density.shape, effects, SolverConfig(boundary="closed", conserve_mass=conserve))
            state = initial_state(density, velocity, setup)
            mass0 = float(state.density.double().sum())
            for _ in range(steps):
                state = step(state, DT, setup)
            out[f"{name}_{'corrected' if conserve else 'raw'}"] = {
                "grid": n,
                "steps": steps,
                "drift": float(state.density.double().sum()) / mass0 - 1.0,
                "finite": bool(torch.isfinite(state.density).all()),
                "max": float(state.density.max()),
            }
    return out


def stream_bandwidth(megabytes: int = 256, repeats: int = 5) -> float:
    """Best bytes / s of a numpy copy (read + write counted)."""
    a = np.ones(megabytes * 2**20 // 4, np.float32)
    b = np.empty_like(a)
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        np.copyto(b, a)
        best = min(best, time.perf_counter() - start)
    return 2 * a.nbytes / best


def bytes_per_step(n: int, cg_iterations: float) -> float:
    """float32 array passes of one step (each array a pass reads or writes counted once) x 4 n^3 bytes.

    The scheme PhiFlow shares: density by MacCormack (velocity at the points: read u, v, w, write
    3; two traces: read 4, write 1 each; correction: read 6, write 1: 19 passes), each velocity
    component semi-Lagrangian (6 + 5 = 11 passes, 3 of them); buoyancy 3, projection set-up 12,
    gradient 12. A CG iteration: A d (5), two dots (4), x and r updates (6), norm (1) and the
    V-cycle: 2 + 2 damped Jacobi sweeps (each A z and an update: 8 passes) and a residual (5) on
    the top level, times 8/7 for the coarser levels: about 41 + 16 = 57.
    """
    passes = 19 + 3 * 11 + 3 + 12 + 12 + 57 * cg_iterations
    return passes * 4.0 * n**3


def speed(n: int, steps: int, phi_steps: int) -> dict:
    import phiflow_scheme

    density, velocity = initial_fields(n)
    setup = make_setup(density.shape, Effects(buoyancy=BUOYANCY, reference_density=1.0), phiflow_config())
    state = initial_state(density, velocity, setup)
    state = step(state, DT, setup)  # compile
    times, iterations = [], []
    for _ in range(steps):
        start = time.perf_counter()
        state = step(state, DT, setup)
        times.append(time.perf_counter() - start)
        iterations.append(state.stats.cg_iterations)
    faces = [q.cpu().numpy().copy() for q in (state.u, state.v, state.w)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        phiflow_scheme.run(state.density.cpu().numpy(), *faces, 1, DT, BUOYANCY, 1.0, TOLERANCE, ABS_TOLERANCE)  # warm-up
        start = time.perf_counter()
        phiflow_scheme.run(state.density.cpu().numpy(), *faces, phi_steps, DT, BUOYANCY, 1.0, TOLERANCE, ABS_TOLERANCE)
        phi_step = (time.perf_counter() - start) / phi_steps
    default_setup = make_setup(density.shape, Effects(buoyancy=BUOYANCY, reference_density=1.0), SolverConfig(boundary="closed"))
    default_state = step(initial_state(density, velocity, default_setup), DT, default_setup)
    default_times = []
    for _ in range(steps):
        start = time.perf_counter()
        default_state = step(default_state, DT, default_setup)
        default_times.append(time.perf_counter() - start)
    bandwidth = stream_bandwidth()
    ours = float(np.median(times))
    bound = bytes_per_step(n, float(np.median(iterations))) / bandwidth
    return {
        "grid": n,
        "ours_seconds_per_step": ours,
        "ours_cg_iterations_median": float(np.median(iterations)),
        "phiflow_seconds_per_step_float64": phi_step,
        "speedup": phi_step / ours,
        "ours_default_scheme_seconds_per_step": float(np.median(default_times)),
        "stream_copy_GBps": bandwidth / 1e9,
        "bandwidth_bound_seconds": bound,
        "step_over_bound": ours / bound,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="bench/results/simulation.json")
    parser.add_argument("--quick", action="store_true", help="small grids and few steps (a smoke test of this script)")
    args = parser.parse_args()
    set_threads(THREADS)
    taichi_runtime.init(THREADS)
    grids = (16,) if args.quick else (32, 64)
    steps = 5 if args.quick else 50
    result = {"threads": THREADS, "cg_rel_tol": TOLERANCE, "cg_abs_tol": ABS_TOLERANCE, "dt": DT, "buoyancy": BUOYANCY}
    result["phiflow_agreement"] = [agreement(n, steps) for n in grids]
    print(json.dumps(result["phiflow_agreement"], indent=1), flush=True)
    result["mass_drift_200_steps"] = mass_drift(16 if args.quick else 64, 10 if args.quick else 200)
    print(json.dumps(result["mass_drift_200_steps"], indent=1), flush=True)
    result["speed"] = speed(grids[-1], 3 if args.quick else 20, 1 if args.quick else 5)
    print(json.dumps(result["speed"], indent=1), flush=True)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
