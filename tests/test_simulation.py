"""Scenarios on an asset's grids: units, padding, the effects that run, and the config they come from."""

import numpy as np
import pytest
import yaml

from tests.conftest import REPO
from wildsmoke.core import taichi_runtime
from wildsmoke.simulate import scenarios as S
from wildsmoke.simulate.eulerian.state import SolverConfig

SCHEMA = REPO / "schemas" / "config.schema.yaml"


@pytest.fixture(scope="module", autouse=True)
def _taichi():
    taichi_runtime.init(1)


def _asset_grid(shape=(10, 12, 10)):
    x = np.stack(np.meshgrid(*[np.arange(n) + 0.5 for n in shape], indexing="ij"), axis=-1)
    density = np.exp(-((x - np.array(shape) / 2) ** 2).sum(-1) / 4.0).astype(np.float32)
    return density, np.zeros(shape + (3,), np.float32)


def test_settings_become_a_scenario():
    scenario = S.Scenario.from_settings(
        {
            "steps": 7,
            "dt": 0.5,
            "frame": 3,
            "padding": 2,
            "effects": {
                "buoyancy": "asset",
                "wind": [0.005, 0, 0],
                "local_wind": {"force": [0, 0.01, 0]},
                "obstacle": {"centre": [5, 6, 5]},
            },
            "solver": {"boundary": "closed", "limiter": "clamp"},
        }
    )
    assert (scenario.steps, scenario.dt, scenario.frame, scenario.padding) == (7, 0.5, 3, 2)
    assert scenario.wind == (0.005, 0, 0) and scenario.local_wind.radius == 30.0 and scenario.obstacle.radius == 10.0
    assert scenario.solver == SolverConfig(boundary="closed", limiter="clamp")
    effects = S.effects_for(scenario, (20, 20, 20), asset_buoyancy=0.3, reference_density=2.0)
    assert effects.buoyancy == 0.3 and effects.local_wind_region.centre == (10.0, 10.0, 10.0)


@pytest.mark.parametrize(
    "effects,present,absent",
    [
        ({"wind": [0.01, 0, 0]}, {"advect", "wind", "project"}, {"obstacle", "buoyancy", "local_wind"}),
        ({"obstacle": {"centre": [7, 9, 7], "radius": 2}}, {"advect", "obstacle", "project"}, {"wind", "buoyancy"}),
        ({"buoyancy": "asset"}, {"buoyancy"}, {"wind", "obstacle", "local_wind"}),
    ],
)
def test_only_the_scenarios_effects_run(effects, present, absent):
    density, velocity = _asset_grid()
    scenario = S.Scenario.from_settings({"steps": 3, "padding": 2, "effects": effects})
    result = S.run(scenario, density, velocity, np.zeros(3), 0.05, 24.0, asset_buoyancy=0.5)
    operators = set(result["operators"])
    assert present <= operators and not (absent & operators)
    assert (result["effects"].obstacle is None) == ("obstacle" not in effects)


def test_grid_padding_and_origin():
    density, velocity = _asset_grid()
    origin, voxel = np.array([-1.0, 0.0, 2.0]), 0.05
    result = S.run(S.Scenario.from_settings({"steps": 2, "padding": 3}), density, velocity, origin, voxel, 20.0, 0.0)
    assert result["density"].shape == (3, 16, 18, 16) and result["velocity"].shape == (3, 16, 18, 16, 3)
    np.testing.assert_allclose(result["origin"], origin - 3 * voxel)
    np.testing.assert_allclose(result["density"][0][3:-3, 3:-3, 3:-3], density, atol=1e-6)


def test_velocity_units_world_to_cells_and_back():
    """A uniform 0.2 world units / s flow over an open, unpadded grid: at 20 fps and 0.05 per cell
    that is 0.2 cells a frame, kept by the projection and carrying the blob 0.4 cells in 2 frames."""
    density, velocity = _asset_grid((16, 10, 10))
    velocity[..., 0] = 0.2
    voxel, fps = 0.05, 20.0
    result = S.run(S.Scenario.from_settings({"steps": 2, "padding": 0}), density, velocity, np.zeros(3), voxel, fps, 0.0)
    np.testing.assert_allclose(result["velocity"][:, ..., 0], 0.2, atol=1e-5)
    x = np.arange(16)
    centre = [(d.sum(axis=(1, 2)) * x).sum() / d.sum() for d in result["density"][[0, -1]]]
    assert abs(centre[1] - centre[0] - 2 * 0.2 / fps / voxel) < 0.02


def test_previews_helpers():
    density = np.zeros((4, 6, 8, 5), np.float32)
    density[:, 1, 6, :] = 1.0
    top = S.top_view(density)
    assert top.shape == (4, 8, 6) and top[0, 1, 1] == 1.0  # y up: row 1 from the top is y = 6
    assert top.max() <= 1.0 and top.min() >= 0.0
    outlined = S.top_view(np.zeros_like(density), S.Obstacle((3.0, 4.0, 2.0), 2.0))
    assert outlined[0, 4 - 2, 2] == 1.0 and outlined[0, 3, 3] == 0.0  # (x 2.5, y 6.5) on the rim; the centre empty
    assert np.isfinite(S.top_view(np.zeros_like(density))).all()
    assert S.preview_steps(100, 5).tolist() == [0, 25, 50, 75, 100]
    assert S.preview_steps(2, 48).tolist() == [0, 1, 2]


def test_schema_scenario_defaults_match_the_dataclasses():
    with open(SCHEMA) as handle:
        scenario = yaml.safe_load(handle)["$defs"]["scenario"]["properties"]
    assert {k: scenario[k]["default"] for k in ("steps", "dt", "padding")} == {
        "steps": S.Scenario.steps,
        "dt": S.Scenario.dt,
        "padding": S.Scenario.padding,
    }
    effects = scenario["effects"]["properties"]
    assert effects["local_wind"]["properties"]["radius"]["default"] == S.LocalWind.radius
    assert effects["obstacle"]["properties"]["radius"]["default"] == S.Obstacle.radius


def test_schema_solver_settings_match_the_solver():
    import dataclasses

    with open(SCHEMA) as handle:
        solver = yaml.safe_load(handle)["$defs"]["scenario"]["properties"]["solver"]["properties"]
    fields = {f.name: f.default for f in dataclasses.fields(SolverConfig)}
    assert set(solver) == set(fields)
    for name, default in fields.items():
        assert solver[name]["default"] == default, name


def test_reserved_and_bad_scenarios_are_refused():
    from wildsmoke.config import ConfigError, check_scenes, schema_errors

    base = yaml.safe_load((REPO / "config.yaml").read_text())
    bad = yaml.safe_load((REPO / "config.yaml").read_text())
    for reserved in ("reconstruction", "asset"):
        bad["scenes"]["toy"]["simulate"] = {reserved: {"steps": 3}}
        with pytest.raises(ConfigError, match=reserved):
            schema_errors(bad, SCHEMA)
    bad["scenes"]["toy"]["simulate"] = {"late": {"frame": 99}}
    schema_errors(bad, SCHEMA)
    with pytest.raises(ConfigError, match="frame = 99"):
        check_scenes(bad)
    schema_errors(base, SCHEMA)
