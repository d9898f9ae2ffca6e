"""Scenarios: an asset's grids edited by the Eulerian solver (:mod:`wildsmoke.eulerian`). Pure numerics.

Units of a scenario (the paper's, whose PhiFlow runs step one frame at a time on the grid): lengths
in grid cells of the asset (``voxel_size`` world units each), time in video frames (``1 / fps``
seconds). So ``dt = 1`` is one frame, wind is an acceleration in cells / frame^2 (the paper's
global wind is (0.005, 0, 0)), sphere centres are cells from the corner of the simulation grid,
and radii are cells. The simulation grid is the asset's grid with ``padding`` cells of clean air
added on every side, so the smoke has room to move; its origin moves out by as much.
"""

import json
import math
from dataclasses import dataclass, field

import numpy as np

from wildsmoke.simulate.eulerian.solver import initial_state, make_setup, simulate
from wildsmoke.simulate.eulerian.state import Effects, SolverConfig, Sphere

DISPLAY_FLOOR = 1e-6  # previews are divided by their maximum, floored here
OUTLINE_HALF_WIDTH = 0.5  # cells: pixels this close to an obstacle's rim are drawn as its outline
LAYOUT = "cell (i,j,k) centre = origin + (i+0.5, j+0.5, k+0.5) * voxel_size; y up"  # the asset grid's, io/asset.py


@dataclass(frozen=True)
class LocalWind:
    """Wind ``force`` (cells / frame^2) inside a sphere; ``centre`` None = the grid's centre."""

    force: tuple[float, float, float]
    radius: float = 30.0
    centre: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class Obstacle:
    """A static solid sphere: ``centre`` (cells from the simulation grid's corner), ``radius`` (cells)."""

    centre: tuple[float, float, float]
    radius: float = 10.0


@dataclass(frozen=True)
class Scenario:
    """One simulation of a scene (config ``scenes.NAME.simulate.SCENARIO``).

    steps: steps to take; dt: frames per step. frame: the asset frame to start from (None: the
    last training frame). padding: cells of air added on each side of the asset's grid.
    buoyancy: None (no buoyancy pass), "asset" (the learned value) or cells / frame^2 at the
    initial peak density. wind: a global constant acceleration (cells / frame^2) or None.
    local_wind, obstacle: or None. solver: :class:`wildsmoke.simulate.eulerian.state.SolverConfig` settings.
    """

    steps: int = 100
    dt: float = 1.0
    frame: int | None = None
    padding: int = 8
    buoyancy: float | str | None = None
    wind: tuple[float, float, float] | None = None
    local_wind: LocalWind | None = None
    obstacle: Obstacle | None = None
    solver: SolverConfig = field(default_factory=SolverConfig)

    @staticmethod
    def from_settings(settings: dict) -> "Scenario":
        """From the validated config entry: ``{steps, dt, frame, padding, effects: {...}, solver: {...}}``."""
        effects = settings.get("effects", {})
        local = effects.get("local_wind")
        obstacle = effects.get("obstacle")
        return Scenario(
            steps=int(settings.get("steps", Scenario.steps)),
            dt=float(settings.get("dt", Scenario.dt)),
            frame=settings.get("frame"),
            padding=int(settings.get("padding", Scenario.padding)),
            buoyancy=effects.get("buoyancy"),
            wind=tuple(effects["wind"]) if "wind" in effects else None,
            local_wind=LocalWind(
                tuple(local["force"]),
                local.get("radius", LocalWind.radius),
                tuple(local["centre"]) if "centre" in local else None,
            )
            if local
            else None,
            obstacle=Obstacle(tuple(obstacle["centre"]), obstacle.get("radius", Obstacle.radius)) if obstacle else None,
            solver=SolverConfig(**settings.get("solver", {})),
        )

    def start_frame(self, train_frames: int) -> int:
        """The asset frame the simulation starts from: ``frame``, or the last of ``train_frames``."""
        return train_frames - 1 if self.frame is None else self.frame


def pad_grids(
    density: np.ndarray, velocity: np.ndarray, origin: np.ndarray, voxel: float, padding: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Density (X,Y,Z) and velocity (X,Y,Z,3) with ``padding`` zero cells on every side; the new origin."""
    pad = [(padding, padding)] * 3
    return (np.pad(density, pad), np.pad(velocity, pad + [(0, 0)]), np.asarray(origin, np.float64) - padding * voxel)


def effects_for(scenario: Scenario, shape: tuple[int, int, int], asset_buoyancy: float, reference_density: float) -> Effects:
    """The solver's effects: ``asset_buoyancy`` in cells / frame^2, ``reference_density`` the initial peak."""
    buoyancy = asset_buoyancy if scenario.buoyancy == "asset" else scenario.buoyancy
    centre = tuple(0.5 * n for n in shape)
    local = scenario.local_wind
    return Effects(
        buoyancy=None if buoyancy is None else float(buoyancy),
        reference_density=reference_density,
        wind=scenario.wind,
        local_wind=local.force if local else None,
        local_wind_region=Sphere(local.centre or centre, local.radius) if local else None,
        obstacle=Sphere(scenario.obstacle.centre, scenario.obstacle.radius) if scenario.obstacle else None,
    )


def run(
    scenario: Scenario,
    density: np.ndarray,
    velocity: np.ndarray,
    origin: np.ndarray,
    voxel: float,
    fps: float,
    asset_buoyancy: float,
    progress=None,
) -> dict:
    """Simulate from one asset frame.

    density (X,Y,Z), velocity (X,Y,Z,3) world units / s, origin (3,) and voxel (world units) of
    the asset grid; ``asset_buoyancy`` world units / s^2. Returns density (S,X',Y',Z') and velocity
    (S,X',Y',Z',3) world units / s on the padded grid (S = steps + 1, index 0 the start), its
    origin and voxel, and per-step ``operators``, ``cg_iterations``, ``substeps``, ``cfl``.
    """
    if not (voxel > 0 and fps > 0):
        raise ValueError(f"simulation.run: voxel {voxel} and fps {fps} must be positive")
    frame_seconds = 1.0 / fps
    to_cells = frame_seconds / voxel  # world units / s -> cells / frame
    density, velocity, grid_origin = pad_grids(density, velocity * to_cells, origin, voxel, scenario.padding)
    reference = float(density.max())
    effects = effects_for(scenario, density.shape, asset_buoyancy * frame_seconds**2 / voxel, reference)
    setup = make_setup(density.shape, effects, scenario.solver)
    state = initial_state(density.astype(np.float32), velocity.astype(np.float32), setup)
    densities, velocities, stats = simulate(state, setup, scenario.steps, scenario.dt, progress)
    return {
        "density": densities,
        "velocity": velocities / to_cells,
        "origin": grid_origin,
        "voxel_size": voxel,
        "operators": sorted({op for s in stats for op in s.operators}),
        "cg_iterations": np.array([s.cg_iterations for s in stats], np.int64),
        "substeps": np.array([s.substeps for s in stats], np.int64),
        "cfl": np.array([s.cfl for s in stats], np.float64),
        "effects": effects,
    }


def top_view(density: np.ndarray, obstacle: Obstacle | None = None) -> np.ndarray:
    """(S, Y, X) column sums along z, y up (the paper's XY plane seen from the z axis), for display.

    Shown as the square root of the sums over their maximum (thin smoke stays visible), in [0, 1];
    an obstacle's outline (its equator, one cell wide) is drawn at 1.
    """
    image = density.sum(axis=3).transpose(0, 2, 1)[:, ::-1]
    image = np.sqrt(np.clip(image / max(float(image.max()), DISPLAY_FLOOR), 0.0, 1.0))
    if obstacle is not None:
        rows, cols = image.shape[1:]
        y = rows - 0.5 - np.arange(rows)[:, None]  # row 0 is the top of the grid
        x = np.arange(cols)[None, :] + 0.5
        ring = np.abs(np.hypot(x - obstacle.centre[0], y - obstacle.centre[1]) - obstacle.radius) < OUTLINE_HALF_WIDTH
        image = np.where(ring[None], 1.0, image)
    return image


def preview_steps(steps: int, wanted: int) -> np.ndarray:
    """At most ``wanted`` evenly spread indices of ``steps + 1`` stored states, first and last included."""
    return np.unique(np.round(np.linspace(0, steps, min(wanted, steps + 1))).astype(int))


def cfl_summary(cfl: np.ndarray, substeps: np.ndarray) -> str:
    """One line on the CFL numbers a run met and the substeps they cost."""
    if len(cfl) == 0:
        return "no steps"
    worst = float(np.max(cfl))
    return (
        f"CFL at most {worst:.3g}; {int(np.sum(substeps > 1))} of {len(cfl)} steps split (up to {int(np.max(substeps))} substeps)"
        if math.isfinite(worst)
        else "CFL not finite"
    )


def run_summary(result: dict) -> list[str]:
    """Lines for the log on a :func:`run` result: grid, operators, CFL, CG iterations; the density sum at start and end."""
    density, iterations = result["density"], result["cg_iterations"]
    mass = density.reshape(len(density), -1).sum(axis=1)
    return [
        f"grid {density.shape[1:]}, operators {result['operators']}; {cfl_summary(result['cfl'], result['substeps'])}; "
        f"CG iterations per step median {int(np.median(iterations))}, max {int(iterations.max())}",
        f"density sum: start {mass[0]:.6g}, end {mass[-1]:.6g}",
    ]


def simulation_file(result: dict, scenario: Scenario, start_frame: int, fps: float) -> tuple[dict, dict]:
    """The datasets and root attributes of ``sim/{scenario}.h5`` (formats: io/formats.py) for a :func:`run` result."""
    effects = result["effects"]
    datasets = {
        "density": result["density"],
        "velocity": result["velocity"].astype(np.float32),
        "cg_iterations": result["cg_iterations"],
        "substeps": result["substeps"],
        "cfl": result["cfl"],
    }
    attrs = {
        "origin": result["origin"],
        "voxel_size": result["voxel_size"],
        "layout": LAYOUT,
        "up_axis": "y",
        "fps": fps,
        "start_frame": start_frame,
        "steps": scenario.steps,
        "dt_frames": scenario.dt,
        "operators": json.dumps(result["operators"]),
        "buoyancy_cells_per_frame2": -1.0 if effects.buoyancy is None else effects.buoyancy,
    }
    return datasets, attrs
