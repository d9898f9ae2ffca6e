"""The config's stage sections and ``docs/config.md``, generated from the settings dataclasses.

``python -m wildsmoke.schema`` rewrites the stage sections of ``schemas/config.schema.yaml``
(the scene and suite parts there are written by hand) and ``docs/config.md``; a test holds
both equal to what this module generates. No stage imports this module (it imports them all),
so editing it reruns nothing.
"""

import argparse
import dataclasses
from pathlib import Path

import yaml

from wildsmoke.asset.grids import AssetConfig
from wildsmoke.cameras.model import CameraConfig
from wildsmoke.cameras.pointmaps import GeometryConfig
from wildsmoke.clean.annotate import AnnotateConfig
from wildsmoke.clean.dehaze.fine_tuning import DehazeConfig
from wildsmoke.clean.extract import ExtractConfig
from wildsmoke.clean.masks.propagate import MaskConfig
from wildsmoke.config import CameraBackend, DehazeWeights
from wildsmoke.core.metrics import EvaluateConfig
from wildsmoke.io.video import IngestConfig
from wildsmoke.particles.gaussians import Switches
from wildsmoke.particles.pbf.solver import PBFConfig
from wildsmoke.particles.physical import PhysicalConfig
from wildsmoke.particles.visual import VisualConfig
from wildsmoke.settings import range_text, schema_properties
from wildsmoke.views.prior_data import PriorDataConfig
from wildsmoke.views.prior_model import PriorModelConfig
from wildsmoke.views.schedule import ViewsConfig

ROOT = Path(__file__).resolve().parent.parent
SCHEMA_PATH = ROOT / "schemas" / "config.schema.yaml"
DOCS_PATH = ROOT / "docs" / "config.md"
# Each stage section: its title, the classes whose fields it holds, and nested sections.
SECTIONS = {
    "ingest": ("The clip", (IngestConfig,), {}),
    "annotate": ("Box prompt", (AnnotateConfig,), {}),
    "geometry": ("DUSt3R geometry import (paper 3.2)", (GeometryConfig,), {}),
    "masks": ("Mask propagation (paper 3.1)", (MaskConfig,), {}),
    "cameras": ("Cameras and initial points (paper 3.2)", (CameraBackend, CameraConfig), {}),
    "views": ("Generated views (paper 3.3)", (ViewsConfig,), {}),
    "dehaze": ("Dehazing fine-tuning (paper 3.1)", (DehazeWeights, DehazeConfig), {}),
    "extract": ("Clean-smoke extraction (paper 3.1)", (ExtractConfig,), {}),
    "physical": ("Physical particles (paper 3.4)", (PhysicalConfig,), {"pbf": ("Position-based fluids", (PBFConfig,))}),
    "visual": ("Visual particles (paper 3.4)", (VisualConfig,), {}),
    "ablation": ("Ablation switches (paper Table 4)", (Switches,), {}),
    "asset": ("Asset export (paper 3.5)", (AssetConfig,), {}),
    "evaluate": ("Evaluation", (EvaluateConfig,), {}),
    "prior": ("View prior training data", (PriorDataConfig,), {}),
    "prior_model": ("View prior: the network and its training", (PriorModelConfig,), {}),
}


def _section(title: str, classes: tuple, nested: dict) -> dict:
    properties = {}
    for cls in classes:
        properties.update(schema_properties(cls))
    for key, (sub_title, sub_classes) in nested.items():
        properties[key] = _section(sub_title, sub_classes, {})
    sources = ", ".join(f"{cls.__module__}.{cls.__name__}" for cls in classes)
    return {
        "type": "object",
        "additionalProperties": False,
        "default": {},
        "description": f"{title}: generated from {sources}",
        "properties": properties,
    }


def schema(hand_written: dict) -> dict:
    """``hand_written`` (the schema file as loaded) with every stage section generated from its classes."""
    generated = dict(hand_written)
    properties = {key: value for key, value in hand_written["properties"].items() if key not in SECTIONS}
    for key, (title, classes, nested) in SECTIONS.items():
        properties[key] = _section(title, classes, nested)
    generated["properties"] = properties
    return generated


HEADER = (
    "# The workflow's config schema. The stage sections (ingest .. evaluate) are generated from the\n"
    "# settings dataclasses by `python -m wildsmoke.schema`: edit those, not these sections.\n"
)


def schema_text(hand_written: dict) -> str:
    return HEADER + yaml.safe_dump(schema(hand_written), sort_keys=False, width=130, allow_unicode=True, default_flow_style=None)


def _rows(classes: tuple, prefix: str) -> list[str]:
    rows = []
    for cls in classes:
        for field in dataclasses.fields(cls):
            meta = field.metadata
            doc = meta["doc"].replace("|", "\\|")  # a bar would end the table cell
            default = list(field.default) if isinstance(field.default, tuple) else field.default
            default_text = "null" if default is None else str(default).lower() if isinstance(default, bool) else str(default)
            allowed = "true \\| false" if isinstance(default, bool) else range_text(meta)
            rows.append(f"| `{prefix}{field.name}` | {default_text} | {allowed} | {meta['unit'] or '–'} | {doc} |")
    return rows


def setting_classes() -> list[type]:
    """Every settings class of the config, nested sections' included, in section order."""
    return [
        cls for _, classes, nested in SECTIONS.values() for cls in (*classes, *(c for _, sub in nested.values() for c in sub))
    ]


def docs_text() -> str:
    """docs/config.md: every setting with its default, range, unit and description."""
    tables = {
        key: _rows(classes, "") + [row for sub_key, (_, sub) in nested.items() for row in _rows(sub, f"{sub_key}.")]
        for key, (_, classes, nested) in SECTIONS.items()
    }
    lines = [
        "# Settings",
        "",
        "Generated by `python -m wildsmoke.schema` from the settings dataclasses; do not edit by hand.",
        f"{sum(map(len, tables.values()))} settings. Set any of them in `config.yaml` under its section; "
        "the rest keep their defaults.",
        "A stage's output records the resolved settings in its provenance.",
        "",
    ]
    for key, rows in tables.items():
        header = ["| setting | default | range | unit | description |", "|---|---|---|---|---|"]
        lines += [f"## `{key}`: {SECTIONS[key][0]}", "", *header, *rows, ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.parse_args(argv)
    with open(SCHEMA_PATH) as handle:
        hand_written = yaml.safe_load(handle)
    SCHEMA_PATH.write_text(schema_text(hand_written))
    DOCS_PATH.write_text(docs_text())
    print(f"wrote {SCHEMA_PATH.relative_to(ROOT)} and {DOCS_PATH.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
