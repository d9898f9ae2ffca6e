import copy

import pytest
import yaml

from tests.conftest import REPO
from wildsmoke.config import (
    STAGE_SECTIONS,
    ConfigError,
    GivenSettings,
    check_scenes,
    scene_section,
    schema_errors,
    stage_config,
)
from wildsmoke.presets import PRESETS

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
        # a setting that is gone (an experiment's leftover) is refused by name, not silently ignored
        (lambda c: c.update(physical={"future_velocity": "flow"}), r"future_velocity.*physical.*allowed keys"),
        (lambda c: c.update(extract={"dense_radiance": "haze"}), r"dense_radiance.*extract.*allowed keys"),
        (lambda c: c.update(dehaze={"reveal_method": "dust3r"}), r"dehaze\.reveal_method = 'dust3r': .*depth.*flow"),
        (lambda c: c.update(extract={"dense_reveal_method": "pose"}), r"extract\.dense_reveal_method = 'pose': .*depth.*flow"),
        # a setting that moved is refused with the key it moved to
        (
            lambda c: c.update(cameras={"conf_threshold": 3.0}),
            r"^config: cameras\.conf_threshold = 3\.0: .*now geometry\.conf_threshold",
        ),
        (lambda c: c.update(geometry={"conf_threshold": 0.5}), r"geometry\.conf_threshold = 0\.5: .*minimum"),
        # a scene's own settings are checked as its stage section is
        (
            lambda c: c["scenes"]["toy"].update(settings={"visual": {"iterations_per_frame": -1}}),
            r"scenes\.toy\.settings\.visual\.iterations_per_frame = -1: .*minimum",
        ),
        (lambda c: c["scenes"]["toy"].update(settings={"visul": {}}), r"visul.*scenes\.toy\.settings.*allowed keys: .*visual"),
        (lambda c: c["scenes"]["toy"].update(preset="fastest"), r"scenes\.toy\.preset = 'fastest': .*default"),
    ],
)
def test_schema_errors_name_key_value_and_expectation(config, edit, message):
    bad = copy.deepcopy(config)
    edit(bad)
    with pytest.raises(ConfigError, match=message) as error:
        schema_errors(bad, SCHEMA)
    assert "\n" not in str(error.value)


def test_a_scene_runs_its_section_then_its_preset_then_what_the_config_writes_then_its_own_settings(config):
    from snakemake.utils import validate

    config["visual"] = {"seed": 3}
    config["physical"] = {"pbf": {"solver_iterations": 5}}
    config["scenes"]["toy"]["settings"] = {"visual": {"iterations_per_frame": 7}, "physical": {"pbf": {"dt": 0.5}}}
    given = GivenSettings.of(config)
    validate(config, str(SCHEMA), set_default=True)  # fills every default, as the workflow does
    presets = {**PRESETS, "default": {"visual": {"seed": 9, "first_frame_iterations": 11, "iterations_per_frame": 12}}}
    visual = scene_section(config, given, presets, "toy", "visual")
    # the config's own seed beats the preset's, the preset beats the default, the scene's setting beats both
    assert (visual["seed"], visual["first_frame_iterations"], visual["iterations_per_frame"]) == (3, 11, 7)
    assert visual["copies_per_point"] == config["visual"]["copies_per_point"]
    pbf = scene_section(config, given, presets, "toy", "physical")["pbf"]  # nested sections merge key by key
    assert (pbf["solver_iterations"], pbf["dt"], pbf["kernel_radius"]) == (5, 0.5, config["physical"]["pbf"]["kernel_radius"])


def test_presets_are_the_schemas_choices_and_valid_stage_settings(config):
    schema = yaml.safe_load(SCHEMA.read_text())
    assert schema["$defs"]["preset"]["enum"] == list(PRESETS)
    assert list(schema["$defs"]["scene_settings"]["properties"]) == list(STAGE_SECTIONS)
    for name, preset in PRESETS.items():
        assert set(preset) <= set(STAGE_SECTIONS), name
        config["scenes"]["toy"]["preset"] = name
        config["scenes"]["toy"]["settings"] = preset  # checked as a scene's settings are
        schema_errors(config, SCHEMA)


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


def test_schema_and_settings_docs_are_generated_from_the_dataclasses():
    # `python -m wildsmoke.schema` writes both; a dataclass edited without rerunning it fails here
    from wildsmoke.schema import DOCS_PATH, docs_text, schema_text

    with open(SCHEMA) as handle:
        committed = handle.read()
    assert committed == schema_text(yaml.safe_load(committed))
    assert DOCS_PATH.read_text() == docs_text()


def test_every_setting_has_a_description_and_a_default_inside_its_range():
    import dataclasses

    from wildsmoke.schema import setting_classes

    classes = setting_classes()
    names = [(c.__name__, f.name) for c in classes for f in dataclasses.fields(c)]
    assert len(names) == len(set(names)) > 180
    for cls in classes:
        cls()  # each default inside its range (check_settings in __post_init__)
        for field in dataclasses.fields(cls):
            assert 10 <= len(field.metadata["doc"]) <= 100, f"{cls.__name__}.{field.name}"


def test_a_setting_outside_its_range_is_refused_in_the_config_and_in_the_library(config):
    from wildsmoke.particles.visual import VisualConfig

    bad = copy.deepcopy(config)
    bad["visual"] = {"position_lr": 0.0}
    with pytest.raises(
        ConfigError,
        match=r"^config: visual\.position_lr = 0\.0: .*less than or equal to the minimum of 0\.0 \(Adam learning rate",
    ):
        schema_errors(bad, SCHEMA)
    with pytest.raises(ValueError, match=r"VisualConfig\.position_lr = 0\.0: expected > 0\.0"):
        VisualConfig(position_lr=0.0)


def test_check_settings_refuses_nan_short_tuples_and_unknown_choices():
    from dataclasses import dataclass

    from wildsmoke.settings import check_settings, setting

    @dataclass(frozen=True)
    class Example:
        gain: float = setting(1.0, "a gain", minimum=0.0)
        offsets: tuple[float, ...] = setting((1.0,), "some offsets", maximum=10.0, min_items=1)
        method: str = setting("depth", "a method", choices=("depth", "flow"))

        def __post_init__(self):
            check_settings(self)

    Example()
    for bad, message in [
        ({"gain": float("nan")}, r"Example\.gain = nan: expected a finite number"),
        ({"gain": -1.0}, r"Example\.gain = -1\.0: expected >= 0\.0"),
        ({"offsets": ()}, r"Example\.offsets = \(\): expected at least 1 items"),
        ({"offsets": (1.0, 11.0)}, r"Example\.offsets = \(1\.0, 11\.0\): expected <= 10\.0"),
        ({"method": "pose"}, r"Example\.method = 'pose': expected one of 'depth', 'flow'"),
    ]:
        with pytest.raises(ValueError, match=message):
            Example(**bad)


def test_resolved_settings_fill_every_stage_section(config):
    # the workflow validates with set_default: a stage's params, and so its provenance, hold every setting
    import dataclasses

    from snakemake.utils import validate

    from wildsmoke.clean.masks.propagate import MaskConfig
    from wildsmoke.particles.pbf.solver import PBFConfig

    validate(config, str(SCHEMA), set_default=True)
    assert set(config["masks"]) == {f.name for f in dataclasses.fields(MaskConfig)}
    assert config["physical"]["pbf"]["kernel_radius"] == PBFConfig().kernel_radius
    assert config["dehaze"]["weights"] is None


def box_scene(box):
    """Edit: the toy scene prompted by ``box`` instead of its reference mask."""

    def edit(c):
        del c["scenes"]["toy"]["reference_mask"]
        c["scenes"]["toy"]["box"] = box

    return edit


@pytest.mark.parametrize(
    "edit, message",
    [
        (
            lambda c: c["scenes"]["toy"].update(box=[0, 0, 5, 5]),
            r"^config: scenes\.toy: give exactly one of `box` or `reference_mask` \(has both: box = \[0, 0, 5, 5\], "
            r"reference_mask = 'data/toy/reference_mask\.png'\)$",
        ),
        (
            lambda c: c["scenes"]["toy"].pop("reference_mask"),
            r"^config: scenes\.toy: give exactly one of `box` or `reference_mask` \(has neither: reference_mask is a png "
            r"of the reference frame \(nonzero = smoke\), box is \[x0, y0, x1, y1\]",
        ),
        (
            box_scene([0, -1, 5, 5]),
            r"^config: scenes\.toy\.box = \[0, -1, 5, 5\]: item 1 = -1 is negative; expected "
            r"\[x0, y0, x1, y1\], four numbers >= 0 in source pixels",
        ),
        (box_scene([0, "a", 5, 5]), r"^config: scenes\.toy\.box = \[0, 'a', 5, 5\]: item 1 = 'a' is not a number; expected"),
        (box_scene([0, True, 5, 5]), r"^config: scenes\.toy\.box = \[0, True, 5, 5\]: item 1 = True is not a number"),
        (box_scene([0, 1, 5]), r"^config: scenes\.toy\.box = \[0, 1, 5\]: 3 values, not 4; expected \[x0, y0, x1, y1\]"),
        (box_scene(5), r"^config: scenes\.toy\.box = 5: not a list; expected \[x0, y0, x1, y1\]"),
        (box_scene([0, 1, 5, float("nan")]), r"^config: scenes\.toy\.box = \[0, 1, 5, nan\]: item 3 = nan is not finite"),
        (
            box_scene([5, 1, 5, 4]),
            r"^config: scenes\.toy\.box = \[5, 1, 5, 4\]: x1 = 5 is not greater than x0 = 5; "
            r"expected .* with x1 > x0 and y1 > y0",
        ),
        (
            lambda c: c["scenes"]["toy"].update(reference_frame=c["scenes"]["toy"]["frames"]["total"]),
            r"^config: scenes\.toy\.reference_frame = (\d+): the clip keeps frames 0\.\.\d+ \(frames\.total = \1\); "
            r"expected the frame that reference_mask annotates$",
        ),
    ],
)
def test_scene_prompt_errors_name_the_scene_and_what_was_expected(config, edit, message):
    bad = copy.deepcopy(config)
    edit(bad)
    for check in (lambda c: schema_errors(c, SCHEMA), check_scenes):
        with pytest.raises(ConfigError, match=message) as error:
            check(bad)
        assert "\n" not in str(error.value) and "is not valid under any of the given schemas" not in str(error.value)
        assert str(error.value).count("'video'") == 0  # the scene dict is not printed


def test_a_box_scene_is_valid(config):
    box_scene([560, 1640, 770, 1919.5])(config)
    schema_errors(config, SCHEMA)
    check_scenes(config)


def test_each_tradeoff_point_is_a_copy_of_each_base_scene_with_its_settings(config):
    from wildsmoke.config import add_tradeoff_scenes, tradeoff_points

    config["scenes"]["toy"]["settings"] = {"visual": {"seed": 1}}
    config["tradeoff"] = {"scenes": ["toy"], "points": {"quick": {"settings": {"visual": {"iterations_per_frame": 5}}}}}
    schema_errors(config, SCHEMA)
    add_tradeoff_scenes(config)
    assert [p["name"] for p in tradeoff_points(config)] == ["toy", "toy-quick"]
    copy_ = config["scenes"]["toy-quick"]
    assert copy_["video"] == config["scenes"]["toy"]["video"] and "simulate" not in copy_
    assert copy_["settings"] == {"visual": {"seed": 1, "iterations_per_frame": 5}} and copy_["preset"] == "default"
    check_scenes(config)
    config["tradeoff"]["scenes"] = ["nowhere"]
    with pytest.raises(ConfigError, match=r"tradeoff\.scenes: 'nowhere'.*bench/dev\.yaml"):
        add_tradeoff_scenes(config)
    config["tradeoff"]["scenes"] = ["toy"]
    del config["scenes"]["toy"]["gt"]
    with pytest.raises(ConfigError, match=r"tradeoff\.scenes: 'toy' has no `gt`"):
        add_tradeoff_scenes(config)


def test_a_yaml_list_for_a_tuple_setting_becomes_that_tuple():
    from wildsmoke.config import stage_config
    from wildsmoke.views.schedule import ViewsConfig

    config = stage_config(ViewsConfig, {"offsets": [-20, 15.5]}, "views")
    assert config.offsets == (-20.0, 15.5) and all(type(v) is float for v in config.offsets)
    assert stage_config(ViewsConfig, {}, "views").offsets == ViewsConfig().offsets
