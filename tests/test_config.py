import copy

import pytest
import yaml

from tests.conftest import REPO
from wildsmoke.config import ConfigError, check_scenes, schema_errors, stage_config

SCHEMA = REPO / "schemas" / "config.schema.yaml"


@pytest.fixture
def config():
    with open(REPO / "config.yaml") as handle:
        return yaml.safe_load(handle)


def test_shipped_config_is_valid(config):
    schema_errors(config, SCHEMA)
    check_scenes(config)


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda c: c["scenes"]["toy"].update(smoke="ligth"), r"scenes\.toy\.smoke = 'ligth': .*light.*dense.*auto"),
        (lambda c: c["scenes"]["toy"]["frames"].update(total=0), r"scenes\.toy\.frames\.total = 0: .*minimum"),
        (lambda c: c["scenes"]["toy"].update(vidoe="x.mp4"), r"vidoe.*scenes\.toy.*allowed keys: .*video"),
        (lambda c: c.update(ingest={"max_size": "big"}), r"ingest\.max_size = 'big': .*integer"),
        (lambda c: c["scenes"]["toy"].update(box=[0, 0, 5, 5]), r"scenes\.toy"),
        (lambda c: c.update(physical={"future_velocity": "wind"}), r"physical\.future_velocity = 'wind': .*flow.*flow_fitted_along.*fitted"),
        (lambda c: c.update(physical={"flow_lags": [0, 3]}), r"physical\.flow_lags\.0 = 0: .*minimum"),
        (lambda c: c.update(extract={"dense_radiance": "mask"}), r"extract\.dense_radiance = 'mask': .*haze.*masked"),
        (lambda c: c.update(dehaze={"reveal_method": "dust3r"}), r"dehaze\.reveal_method = 'dust3r': .*depth.*flow"),
        (lambda c: c.update(extract={"dense_reveal_method": "pose"}), r"extract\.dense_reveal_method = 'pose': .*depth.*flow"),
    ],
)
def test_schema_errors_name_key_value_and_expectation(config, edit, message):
    bad = copy.deepcopy(config)
    edit(bad)
    with pytest.raises(ConfigError, match=message) as error:
        schema_errors(bad, SCHEMA)
    assert "\n" not in str(error.value)


def test_train_frames_beyond_total_are_refused(config):
    config["scenes"]["toy"]["frames"] = {"total": 10, "train": 12}
    with pytest.raises(ConfigError, match=r"scenes\.toy\.frames\.train = 12: expected at most frames\.total = 10"):
        check_scenes(config)


def test_stage_config_rejects_unknown_settings():
    from dataclasses import dataclass

    @dataclass(frozen=True)
    class Example:
        sigma: float = 1.0

    assert stage_config(Example, {"sigma": 2.0}, "example").sigma == 2.0
    with pytest.raises(ConfigError, match=r"example\.sigmaa is not a setting of example; allowed: sigma"):
        stage_config(Example, {"sigmaa": 2.0}, "example")


def test_schema_lists_every_stage_setting_with_its_type():
    import dataclasses
    import typing

    from wildsmoke.cameras import CameraConfig
    from wildsmoke.dehaze import DehazeConfig
    from wildsmoke.masks import MaskConfig
    from wildsmoke.particles import Switches
    from wildsmoke.pbf import PBFConfig
    from wildsmoke.physical import PhysicalConfig
    from wildsmoke.views import ViewsConfig
    from wildsmoke.visual import VisualConfig

    with open(SCHEMA) as handle:
        sections = yaml.safe_load(handle)["properties"]
    types = {int: "integer", float: "number", bool: "boolean", str: "string"}
    for key, cls, extra in [("masks", MaskConfig, set()), ("dehaze", DehazeConfig, {"weights"}),
                            ("cameras", CameraConfig, {"backend"}), ("views", ViewsConfig, set()),
                            ("physical", PhysicalConfig, {"pbf"}), ("physical.pbf", PBFConfig, set()),
                            ("visual", VisualConfig, set()), ("ablation", Switches, set())]:
        section = sections
        for part in key.split("."):
            section = section[part] if part in section else section["properties"][part]
        properties = section["properties"]
        hints = typing.get_type_hints(cls)
        assert set(properties) - extra == {f.name for f in dataclasses.fields(cls)}, key
        for name, hint in hints.items():
            assert properties[name]["type"] == types.get(hint, "array"), f"{key}.{name}"
