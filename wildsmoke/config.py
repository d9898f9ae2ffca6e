"""Validation of the workflow config beyond what the JSON schema can say, and stage configs.

``validate_config`` gives one line naming the key, the value and what was expected, so a
typo stops the run before any job starts.
"""

import copy
import dataclasses
import math
import os
import typing

import jsonschema
import yaml

from wildsmoke.settings import check_settings, setting


class ConfigError(ValueError):
    """A bad config value: the message names the key, the value and what was expected."""


def _key(path) -> str:
    return ".".join(str(p) for p in path) or "(top level)"


PROMPTS = ("box", "reference_mask")  # a scene gives exactly one (DESIGN.md, Scene input)
BOX_FORM = "[x0, y0, x1, y1], four numbers >= 0 in source pixels of the reference frame with x1 > x0 and y1 > y0"


def _box_problem(box) -> str | None:
    """What is wrong with a scene's ``box`` value, in words, or None."""
    if not isinstance(box, (list, tuple)):
        return "not a list"
    if len(box) != 4:
        return f"{len(box)} values, not 4"
    for i, v in enumerate(box):
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            return f"item {i} = {v!r} is not a number"
        if not math.isfinite(v):
            return f"item {i} = {v!r} is not finite"
        if v < 0:
            return f"item {i} = {v!r} is negative"
    if box[2] <= box[0]:
        return f"x1 = {box[2]!r} is not greater than x0 = {box[0]!r}"
    if box[3] <= box[1]:
        return f"y1 = {box[3]!r} is not greater than y0 = {box[1]!r}"
    return None


def reference_frame(scene: dict) -> int:
    """The frame a scene's box or reference mask annotates (``reference_frame``, default 0); also a suite entry's."""
    return scene.get("reference_frame", 0)


def check_prompts(config: dict) -> None:
    """Each scene's prompt: exactly one of ``box`` or ``reference_mask``, a well-formed box, and a
    ``reference_frame`` (the frame it annotates) inside the clip.

    Called by :func:`schema_errors` before the schema, whose ``oneOf`` would print the whole
    scene twice and say only that it "is not valid under any of the given schemas", and by
    :func:`check_scenes`. Anything that is not a dict of dicts is left to the schema.
    """
    scenes = config.get("scenes") if isinstance(config, dict) else None
    if not isinstance(scenes, dict):
        return
    for name, scene in scenes.items():
        if not isinstance(scene, dict):
            continue
        given = [k for k in PROMPTS if k in scene]
        if len(given) != 1:
            detail = (
                "has both: " + ", ".join(f"{k} = {scene[k]!r}" for k in PROMPTS)
                if given
                else "has neither: reference_mask is a png of the reference frame (nonzero = smoke), box is " + BOX_FORM
            )
            raise ConfigError(f"config: scenes.{name}: give exactly one of `box` or `reference_mask` ({detail})")
        if "box" in scene:
            problem = _box_problem(scene["box"])
            if problem:
                raise ConfigError(f"config: scenes.{name}.box = {scene['box']!r}: {problem}; expected {BOX_FORM}")
        reference, frames = reference_frame(scene), scene.get("frames")
        total = frames.get("total") if isinstance(frames, dict) else None
        if isinstance(reference, int) and isinstance(total, int) and reference >= total > 0:  # total < 2: the schema's error
            raise ConfigError(
                f"config: scenes.{name}.reference_frame = {reference}: the clip keeps frames 0..{total - 1} "
                f"(frames.total = {total}); expected the frame that {given[0]} annotates"
            )


# Settings that moved to another section: (old section, key) -> the new key, refused by name.
MOVED_SETTINGS = {
    ("cameras", "conf_threshold"): "geometry.conf_threshold",  # DUSt3R's confidence, read once by the geometry stage
}


def check_moved(config: dict) -> None:
    """A setting given under its old section (:data:`MOVED_SETTINGS`) is refused with its new key."""
    for (section, key), moved in MOVED_SETTINGS.items():
        given = config.get(section) if isinstance(config, dict) else None
        if isinstance(given, dict) and key in given:
            raise ConfigError(f"config: {section}.{key} = {given[key]!r}: this setting is now {moved}; move it there")


def schema_errors(config: dict, schema_path: str | os.PathLike) -> None:
    """Raise ConfigError for the most relevant schema violation of ``config``, if any.

    Moved settings (:func:`check_moved`) and the scenes' prompts (:func:`check_prompts`) are checked first.
    """
    check_moved(config)
    check_prompts(config)
    with open(schema_path) as handle:
        schema = yaml.safe_load(handle)
    validator = jsonschema.Draft202012Validator(schema)
    error = jsonschema.exceptions.best_match(validator.iter_errors(config))
    if error is None:
        return
    key = _key(error.absolute_path)
    expected = error.schema.get("description", "")
    if error.validator == "additionalProperties":
        allowed = sorted(error.schema.get("properties", {}))
        raise ConfigError(f"config: {error.message} at {key}; allowed keys: {', '.join(allowed)}")
    detail = f" ({expected})" if expected else ""
    raise ConfigError(f"config: {key} = {error.instance!r}: {error.message}{detail}")


def check_scenes(config: dict) -> None:
    """Cross-field checks the schema cannot express (and :func:`check_prompts`)."""
    check_prompts(config)
    for name, scene in config["scenes"].items():
        frames = scene["frames"]
        if frames["train"] > frames["total"]:
            raise ConfigError(
                f"config: scenes.{name}.frames.train = {frames['train']}: expected at most frames.total = {frames['total']}"
            )
        for scenario, settings in scene.get("simulate", {}).items():
            start = settings.get("frame")
            if start is not None and start >= frames["total"]:
                raise ConfigError(
                    f"config: scenes.{name}.simulate.{scenario}.frame = {start}: expected a frame of the "
                    f"asset, below frames.total = {frames['total']}"
                )


def stage_config(cls, section: dict, key: str):
    """Build the frozen dataclass ``cls`` from config section ``key``; unknown keys are errors. A list (as YAML
    gives it) for a ``tuple[X, ...]`` setting becomes that tuple of X (the schema has checked its items)."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(section) - set(fields))
    if unknown:
        raise ConfigError(f"config: {key}.{unknown[0]} is not a setting of {key}; allowed: {', '.join(fields)}")
    hints = typing.get_type_hints(cls)
    return cls(**{name: _as_declared(hints[name], value) for name, value in section.items()})


def _as_declared(hint, value):
    """``value`` as the setting's declared type where YAML cannot say it: a list for a ``tuple[X, ...]``."""
    if typing.get_origin(hint) is tuple and isinstance(value, list):
        return tuple(typing.get_args(hint)[0](item) for item in value)
    return value


def stage_configs(section: dict, key: str, cls, sub_key: str, sub_cls) -> tuple:
    """(``cls``, ``sub_cls``) from config section ``key`` and its subsection ``sub_key`` (as :func:`stage_config`).

    The classes come from the caller: this module imports no stage code, since every stage
    script imports it and the stages' code digests (:mod:`wildsmoke.io.codehash`) would cover it.
    """
    settings = dict(section)
    sub = stage_config(sub_cls, settings.pop(sub_key, {}), f"{key}.{sub_key}")
    return stage_config(cls, settings, key), sub


CAMERA_BACKENDS = ("auto", "dust3r", "transforms", "builtin")


@dataclasses.dataclass(frozen=True)
class CameraBackend:
    """The workflow's choice of camera input (rules/common.smk ``camera_backend``)."""

    backend: str = setting("auto", "auto: dust3r if the scene has it, else transforms, else builtin", choices=CAMERA_BACKENDS)

    def __post_init__(self):
        check_settings(self)


@dataclasses.dataclass(frozen=True)
class DehazeWeights:
    """Official weights the dehaze stage may start from (rules/common.smk ``dehaze_weights_input``)."""

    weights: str | None = setting(None, "official DehazeFormer-T checkpoint to start from (docs/errors.md); null: from scratch")


# The scene suite (config ``suite``, bench/suite.yaml): each entry is a synthetic scene's
# generator settings (wildsmoke/synthetic.py SceneSpec); rule synthesize writes its files here,
# and the entry becomes a scene of ``scenes`` that reads them.
SUITE_FILE = "results/synthetic/{name}/{file}"
# Each stage's metrics file in results/{scene}/ that the suite's report reads.
SUITE_STAGE_FILES = {
    "extraction": "extraction_metrics.json",
    "cameras": "camera_metrics.json",
    "views": "view_metrics.json",
    "asset": "metrics.json",
}
SUITE_INPUTS = {"video": "video.mp4", "reference_mask": "reference_mask.png", "dust3r": "dust3r.npz", "gt": "gt.npz"}
TRAIN_FRACTION = 0.89  # training frames of a clip (DESIGN.md: train = round(0.89 * frames))


def train_frames(total: int) -> int:
    """round(TRAIN_FRACTION * total), kept within [1, total - 1] so there is a future frame."""
    return max(1, min(total - 1, round(TRAIN_FRACTION * total)))


def add_suite_scenes(config: dict) -> None:
    """Add a ``scenes`` entry for each ``suite`` entry (after the schema check), reading the files rule synthesize writes."""
    scenes = config.setdefault("scenes", {})
    for name, settings in config.get("suite", {}).items():
        if name in scenes:
            raise ConfigError(f"config: suite.{name}: a scene of that name exists already in `scenes`; rename one")
        entry = {key: SUITE_FILE.format(name=name, file=file) for key, file in SUITE_INPUTS.items()}
        total = settings["frames"]
        scenes[name] = {
            **entry,
            "smoke": settings["smoke"],
            "frames": {"total": total, "train": train_frames(total)},
            "reference_frame": reference_frame(settings),
            **{key: settings[key] for key in SCENE_CHOICES if key in settings},
        }


# The config's stage sections, which a scene may change for itself (``scenes.NAME.preset`` and
# ``scenes.NAME.settings``; wildsmoke/presets.py). The ablation switches stay one per workflow.
STAGE_SECTIONS = (
    "ingest",
    "annotate",
    "geometry",
    "masks",
    "cameras",
    "views",
    "dehaze",
    "extract",
    "physical",
    "visual",
    "asset",
    "evaluate",
)
PIPELINE_STAGES = (  # the rules of one scene, in the order they run (simulate: one job a scenario)
    "ingest",
    "annotate",
    "geometry",
    "masks",
    "cameras",
    "dehaze",
    "extract",
    "views",
    "physical",
    "visual",
    "asset",
    "simulate",
    "export",
    "evaluate",
)
SCENE_CHOICES = ("preset", "settings")  # what a suite entry passes on to its scene


def synthetic_spec(entry: dict) -> dict:
    """A suite entry without what it passes on to its scene (SCENE_CHOICES): the synthetic scene it makes."""
    return {key: value for key, value in entry.items() if key not in SCENE_CHOICES}


@dataclasses.dataclass(frozen=True)
class GivenSettings:
    """What the config itself gives, before the schema fills in defaults: the stage sections
    (``sections``: stage -> dict), each scene's own ``settings`` (scene -> stage -> dict) and the
    trade-off's points (``points``: point -> {preset, settings})."""

    sections: dict
    scenes: dict
    points: dict

    @classmethod
    def of(cls, config: dict) -> "GivenSettings":
        """Deep copies, taken before ``snakemake.utils.validate(..., set_default=True)`` fills the config."""
        sections = {stage: copy.deepcopy(config[stage]) for stage in STAGE_SECTIONS if stage in config}
        scenes = {name: copy.deepcopy(scene.get("settings", {})) for name, scene in config.get("scenes", {}).items()}
        return cls(sections, scenes, copy.deepcopy(config.get("tradeoff", {}).get("points", {})))


def merged(base: dict, over: dict) -> dict:
    """``base`` with ``over``'s keys replacing its own; nested dicts (e.g. ``physical.pbf``) merge key by key."""
    out = copy.deepcopy(base)
    for key, value in over.items():
        out[key] = merged(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else copy.deepcopy(value)
    return out


def scene_section(config: dict, given: GivenSettings, presets: dict, name: str, stage: str) -> dict:
    """The settings of ``stage`` that scene ``name`` runs with, each layer replacing the keys it names:
    the stage section with its defaults, the scene's preset (``presets``: wildsmoke/presets.py, given
    by the caller so that no stage's code digest covers it), the keys the config's stage section
    gives itself (so a setting the user wrote beats a preset), then ``scenes.NAME.settings.STAGE``."""
    preset = presets[config["scenes"][name].get("preset", "default")].get(stage, {})
    section = merged(merged(config[stage], preset), given.sections.get(stage, {}))
    return merged(section, given.scenes.get(name, {}).get(stage, {}))


def tradeoff_points(config: dict) -> list[dict]:
    """The trade-off's points (config ``tradeoff``): ``{"name", "base", "point"}`` per base scene, its own
    point ``default`` first (named as the base), then a scene ``BASE-POINT`` per point."""
    section = config.get("tradeoff", {})
    return [
        {"name": base if point == "default" else f"{base}-{point}", "base": base, "point": point}
        for base in section.get("scenes", [])
        for point in ["default", *section.get("points", {})]
    ]


def add_tradeoff_scenes(config: dict) -> None:
    """Add the scene ``BASE-POINT`` of each trade-off point (after :func:`add_suite_scenes`): the base
    scene's inputs with the point's preset and its settings over the base's, and no simulations."""
    scenes, section = config["scenes"], config.get("tradeoff", {})
    for entry in tradeoff_points(config):
        base, point = entry["base"], entry["point"]
        if base not in scenes:
            raise ConfigError(
                f"config: tradeoff.scenes: {base!r} is not a scene of `scenes` or `suite` "
                "(the development scenes are in bench/dev.yaml: add it with --configfile)"
            )
        if "gt" not in scenes[base]:
            raise ConfigError(f"config: tradeoff.scenes: {base!r} has no `gt`: the trade-off scores against the ground truth")
        if point == "default":
            continue
        if entry["name"] in scenes:
            raise ConfigError(f"config: tradeoff.points.{point}: scene {entry['name']!r} exists already in `scenes`; rename one")
        settings = section["points"][point]
        scene = {key: copy.deepcopy(value) for key, value in scenes[base].items() if key != "simulate"}
        scene["preset"] = settings.get("preset", scene.get("preset", "default"))
        scene["settings"] = merged(scene.get("settings", {}), settings.get("settings", {}))
        scenes[entry["name"]] = scene
