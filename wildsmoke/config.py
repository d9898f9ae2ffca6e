"""Validation of the workflow config beyond what the JSON schema can say, and stage configs.

``validate_config`` gives one line naming the key, the value and what was expected, so a
typo stops the run before any job starts.
"""

import dataclasses
import os

import jsonschema
import yaml


class ConfigError(ValueError):
    """A bad config value: the message names the key, the value and what was expected."""


def _key(path) -> str:
    return ".".join(str(p) for p in path) or "(top level)"


def schema_errors(config: dict, schema_path: str | os.PathLike) -> None:
    """Raise ConfigError for the most relevant schema violation of ``config``, if any."""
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
    """Cross-field checks the schema cannot express."""
    for name, scene in config["scenes"].items():
        frames = scene["frames"]
        if frames["train"] > frames["total"]:
            raise ConfigError(
                f"config: scenes.{name}.frames.train = {frames['train']}: expected at most "
                f"frames.total = {frames['total']}"
            )
        for scenario, settings in scene.get("simulate", {}).items():
            start = settings.get("frame")
            if start is not None and start >= frames["total"]:
                raise ConfigError(f"config: scenes.{name}.simulate.{scenario}.frame = {start}: expected a frame of the "
                                  f"asset, below frames.total = {frames['total']}")
        box = scene.get("box")
        if box is not None and (box[2] <= box[0] or box[3] <= box[1]):
            raise ConfigError(f"config: scenes.{name}.box = {box}: expected [x0, y0, x1, y1] with x1 > x0 and y1 > y0")


def stage_config(cls, section: dict, key: str):
    """Build the frozen dataclass ``cls`` from config section ``key``; unknown keys are errors."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(section) - set(fields))
    if unknown:
        raise ConfigError(f"config: {key}.{unknown[0]} is not a setting of {key}; allowed: {', '.join(fields)}")
    return cls(**section)


def stage_configs(section: dict, key: str, cls, sub_key: str, sub_cls) -> tuple:
    """(``cls``, ``sub_cls``) from config section ``key`` and its subsection ``sub_key`` (as :func:`stage_config`).

    The classes come from the caller: this module imports no stage code, since every stage
    script imports it and the stages' code digests (:mod:`wildsmoke.io.codehash`) would cover it.
    """
    settings = dict(section)
    sub = stage_config(sub_cls, settings.pop(sub_key, {}), f"{key}.{sub_key}")
    return stage_config(cls, settings, key), sub
