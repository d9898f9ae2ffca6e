"""The scene suite's report: each stage's figures per scene, the mean and the worst. Pure numerics (dicts in, text out).

The figures are read from the evaluation outputs' ``metrics`` dicts (extraction_metrics.json,
camera_metrics.json, view_metrics.json, metrics.json); :data:`COLUMNS` names each column, where
it is found and which way is better. A scene that lacks a figure (dense smoke has no dehazed
background) shows "-" and is left out of that column's mean and worst.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

QUARTERS = 4  # the long scenes' mask IoU is shown per quarter of the clip
# Scenes with at least this many frames get the per-quarter IoU: in the 64-frame benchmark a
# quarter is 16 frames, too short for the masks' drift to show; the 270-frame scenes are where it does.
QUARTER_MIN_FRAMES = 128


@dataclass(frozen=True)
class Column:
    """A report column: ``stage`` (extraction | cameras | views | asset), the key path in that stage's
    metrics, whether higher is better, and the format of a value."""

    name: str
    stage: str
    path: tuple[str, ...]
    higher_is_better: bool
    fmt: str = "{:.2f}"


COLUMNS = (
    Column("mask IoU", "extraction", ("mask_iou",), True, "{:.3f}"),
    Column("opacity PSNR", "extraction", ("opacity_psnr",), True),
    Column("smoke PSNR", "extraction", ("smoke_psnr",), True),
    Column("bg PSNR in smoke", "extraction", ("background_psnr_in_smoke",), True),
    Column("false smoke / bright", "extraction", ("false_smoke_bright_frac",), False, "{:.4f}"),
    Column("largest false blob px", "extraction", ("false_smoke_bright_blob_px",), False, "{:.0f}"),
    Column("rot err median deg", "cameras", ("rot_err_median_deg",), False),
    Column("centre err mean rel", "cameras", ("centre_err_mean_rel",), False, "{:.3f}"),
    Column("focal err rel", "cameras", ("focal_err_rel",), False, "{:.3f}"),
    Column("points inside", "cameras", ("points_inside_frac_pose_aligned",), True, "{:.3f}"),
    Column("views smoke PSNR", "views", ("views", "*", "smoke_psnr"), True),
    Column("reconstruction PSNR", "asset", ("reconstruction", "psnr"), True),
    Column("novel view PSNR", "asset", ("novel_view", "psnr"), True),
    Column("future input PSNR", "asset", ("future_input_view", "psnr"), True),
    Column("future novel PSNR", "asset", ("future_novel_view", "psnr"), True),
)


def figure(metrics: dict, path: tuple[str, ...]) -> float | None:
    """The number at ``path`` in ``metrics`` ("*": the mean over that level's entries), or None."""
    if not path:
        return float(metrics) if isinstance(metrics, (int, float)) and math.isfinite(metrics) else None
    if not isinstance(metrics, dict):
        return None
    if path[0] == "*":
        values = [figure(v, path[1:]) for v in metrics.values()]
        values = [v for v in values if v is not None]
        return float(np.mean(values)) if values else None
    return figure(metrics[path[0]], path[1:]) if path[0] in metrics else None


def table(scenes: dict[str, dict[str, dict]], stages: tuple[str, ...]) -> dict:
    """Rows of the report: ``scenes`` maps a scene to {stage: metrics}; the columns of ``stages``.

    Returns {"columns": [names], "rows": {scene: [value or None]}, "mean": [...], "worst":
    [(value, scene) or None]}.
    """
    columns = [c for c in COLUMNS if c.stage in stages]
    rows = {name: [figure(stage_metrics.get(c.stage, {}), c.path) for c in columns] for name, stage_metrics in scenes.items()}
    mean, worst = [], []
    for i, column in enumerate(columns):
        found = [(row[i], name) for name, row in rows.items() if row[i] is not None]
        mean.append(float(np.mean([v for v, _ in found])) if found else None)
        pick = min if column.higher_is_better else max
        worst.append(pick(found, key=lambda item: item[0]) if found else None)
    return {
        "columns": [c.name for c in columns],
        "rows": rows,
        "mean": mean,
        "worst": worst,
        "higher_is_better": [c.higher_is_better for c in columns],
        "formats": [c.fmt for c in columns],
    }


def quarter_ious(per_frame: list[float], quarters: int = QUARTERS) -> list[float]:
    """Mean mask IoU over each of ``quarters`` consecutive, near-equal parts of the clip."""
    parts = np.array_split(np.asarray(per_frame, np.float64), quarters)
    return [float(part.mean()) if part.size else float("nan") for part in parts]


def _cell(value, fmt: str) -> str:
    return "-" if value is None else fmt.format(value)


def markdown(
    title: str, report: dict, settings: dict[str, dict], quarters: dict[str, list[float]], header: dict[str, str]
) -> str:
    """The report as Markdown: ``header`` lines (commit, machine, date), the table with mean and
    worst rows, each scene's settings, and the mask IoU per quarter of ``quarters``' scenes."""
    lines = [f"# {title}", ""]
    lines += [f"- {key}: {value}" for key, value in header.items()]
    lines += ["", "| scene | " + " | ".join(report["columns"]) + " |", "|---|" + "---:|" * len(report["columns"])]
    formats = report["formats"]
    for name, row in report["rows"].items():
        lines.append(f"| {name} | " + " | ".join(_cell(v, f) for v, f in zip(row, formats)) + " |")
    lines.append("| **mean** | " + " | ".join(_cell(v, f) for v, f in zip(report["mean"], formats)) + " |")
    lines.append(
        "| **worst** | "
        + " | ".join("-" if w is None else f"{f.format(w[0])} ({w[1]})" for w, f in zip(report["worst"], formats))
        + " |"
    )
    arrows = ", ".join(f"{c} {'higher' if h else 'lower'}" for c, h in zip(report["columns"], report["higher_is_better"]))
    lines += ["", f"Better: {arrows}. The worst row names the scene.", ""]
    if quarters:
        lines += [
            "## Mask IoU per quarter of the clip",
            "",
            "| scene | " + " | ".join(f"Q{i + 1}" for i in range(QUARTERS)) + " |",
            "|---|" + "---:|" * QUARTERS,
        ]
        lines += [f"| {name} | " + " | ".join(f"{v:.3f}" for v in values) + " |" for name, values in quarters.items()]
        lines.append("")
    lines += ["## Scenes", "", "| scene | settings |", "|---|---|"]
    lines += [f"| {name} | " + ", ".join(f"{k}={v}" for k, v in spec.items()) + " |" for name, spec in settings.items()]
    return "\n".join(lines) + "\n"
