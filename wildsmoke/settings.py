"""How a stage declares its settings: a frozen dataclass whose fields are made by :func:`setting`.

Each field carries its default, its range (or choices), its unit and a one-line description.
The JSON schema's stage sections and ``docs/config.md`` are generated from these classes
(:mod:`wildsmoke.schema`), and :func:`check_settings`, called by each class's
``__post_init__``, holds library callers to the same ranges as the workflow's config.
"""

import dataclasses
import math
import typing

# JSON-schema keywords a setting may carry, by the keyword argument of :func:`setting` that gives them.
BOUNDS = {
    "minimum": "minimum",
    "maximum": "maximum",
    "exclusive_minimum": "exclusiveMinimum",
    "exclusive_maximum": "exclusiveMaximum",
}


def setting(
    default,
    doc: str,
    *,
    unit: str = "",
    minimum: float | None = None,
    maximum: float | None = None,
    exclusive_minimum: float | None = None,
    exclusive_maximum: float | None = None,
    choices: tuple | None = None,
    min_items: int | None = None,
):
    """A settings field: ``default``, a one-line ``doc``, its ``unit`` ("" for a count or a ratio)
    and its range (inclusive ``minimum``/``maximum``, exclusive ones, or ``choices``); a tuple
    setting's bounds hold for each item, ``min_items`` for its length."""
    metadata = {"doc": doc, "unit": unit, "choices": choices, "min_items": min_items, "minimum": minimum, "maximum": maximum}
    metadata.update(exclusive_minimum=exclusive_minimum, exclusive_maximum=exclusive_maximum)
    return dataclasses.field(default=default, metadata=metadata)


def _violation(value, meta: dict) -> str | None:
    """What is wrong with one value against a setting's metadata, in words, or None."""
    if meta.get("choices") is not None:
        return None if value in meta["choices"] else f"expected one of {', '.join(map(repr, meta['choices']))}"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    if not math.isfinite(value):
        return "expected a finite number"
    checks = (
        ("minimum", lambda v, b: v >= b, ">="),
        ("maximum", lambda v, b: v <= b, "<="),
        ("exclusive_minimum", lambda v, b: v > b, ">"),
        ("exclusive_maximum", lambda v, b: v < b, "<"),
    )
    for key, holds, word in checks:
        bound = meta.get(key)
        if bound is not None and not holds(value, bound):
            return f"expected {word} {bound}"
    return None


def check_settings(instance) -> None:
    """Raise ValueError naming the class, field, value and range of the first field out of range."""
    for field in dataclasses.fields(instance):
        if "doc" not in field.metadata:
            continue
        value = getattr(instance, field.name)
        values = value if isinstance(value, (tuple, list)) else (value,)
        min_items = field.metadata.get("min_items")
        if min_items is not None and len(values) < min_items:
            raise ValueError(f"{type(instance).__name__}.{field.name} = {value!r}: expected at least {min_items} items")
        for item in values:
            problem = None if item is None else _violation(item, field.metadata)
            if problem:
                raise ValueError(f"{type(instance).__name__}.{field.name} = {value!r}: {problem}")


JSON_TYPES = {int: "integer", float: "number", bool: "boolean", str: "string"}


def json_type(hint) -> dict:
    """The JSON-schema type of a field's annotation: int, float, bool, str, ``X | None`` or ``tuple[X, ...]``."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is tuple:
        return {"type": "array", "items": {"type": JSON_TYPES[args[0]]}}
    if args and type(None) in args:
        (inner,) = [a for a in args if a is not type(None)]
        return {"type": [JSON_TYPES[inner], "null"]}
    return {"type": JSON_TYPES[hint]}


def schema_properties(cls) -> dict:
    """{field: JSON-schema property} of a settings dataclass: type, range or enum, default, description."""
    hints = typing.get_type_hints(cls)
    properties = {}
    for field in dataclasses.fields(cls):
        meta = field.metadata
        entry = json_type(hints[field.name])
        if meta["choices"] is not None:
            entry["enum"] = list(meta["choices"])
        target = entry["items"] if entry["type"] == "array" else entry
        target.update({BOUNDS[key]: meta[key] for key in BOUNDS if meta.get(key) is not None})
        if meta["min_items"] is not None:
            entry["minItems"] = meta["min_items"]
        entry["default"] = list(field.default) if isinstance(field.default, tuple) else field.default
        entry["description"] = meta["doc"] + (f" [{meta['unit']}]" if meta["unit"] else "")
        properties[field.name] = entry
    return properties


def range_text(meta: dict) -> str:
    """A setting's range in words for the docs: ``0 .. 50``, ``> 0``, ``depth | flow``, or ``any``."""
    if meta.get("choices") is not None:
        return " \\| ".join(str(c) for c in meta["choices"])
    low = meta.get("minimum", meta.get("exclusive_minimum"))
    high = meta.get("maximum", meta.get("exclusive_maximum"))
    low_open, high_open = meta.get("exclusive_minimum") is not None, meta.get("exclusive_maximum") is not None
    if low is not None and high is not None:
        return f"{low} {'<' if low_open else '≤'} x {'<' if high_open else '≤'} {high}"
    if low is not None:
        return f"{'>' if low_open else '≥'} {low}"
    if high is not None:
        return f"{'<' if high_open else '≤'} {high}"
    return "any"
