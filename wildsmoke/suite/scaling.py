"""How each stage's cost grows with the clip: time and peak memory against frames and long side, fitted exponents.

Pure: the inputs are the scenes' cost figures (``wildsmoke.suite.cost``) with the frames and
long side each scene was made at; the outputs a dict, a markdown table and a log-log chart.
Along an axis (frames, or long side) the scenes compared share the other one; the exponent
``p`` is the least-squares slope of ``log cost`` against ``log x`` (cost ~ x^p).
"""

from __future__ import annotations

import cv2
import numpy as np

from wildsmoke.suite.cost import PALETTE, totals

AXES = {"frames": "frames", "size": "long side px"}
MIN_COST = 1e-3  # seconds or MiB: a cost at or below this is taken at this floor before the log
MIN_POINTS = 2  # distinct values an axis needs for a slope
PANEL = (260, 360)  # (H, W) px of one axis's chart
MIN_LOG_SPAN = 1e-6  # decades: a chart axis spans at least this, so one value or equal ones do not divide by zero
PANEL_MARGIN = 36  # px


def axis_series(points: list[dict], axis: str) -> tuple[list[dict], object]:
    """The points along ``axis``: those sharing the other axis's most common value, sorted by ``axis``; and that value.

    points: ``[{"frames": int, "size": int, "stages": {stage: usage | None}}]``.
    """
    other = next(a for a in AXES if a != axis)
    values = [p[other] for p in points]
    groups = {v: [p for p in points if p[other] == v] for v in values}
    best = max(groups, key=lambda v: (len({p[axis] for p in groups[v]}), -values.index(v)), default=None)
    series = sorted(groups.get(best, []), key=lambda p: p[axis])
    return series, best


def exponent(x: list[float], y: list[float]) -> float:
    """Least-squares slope of log y against log x (both floored at MIN_COST); NaN with fewer than MIN_POINTS distinct x."""
    lx, ly = np.log(np.maximum(np.asarray(x, float), MIN_COST)), np.log(np.maximum(np.asarray(y, float), MIN_COST))
    if len(np.unique(lx)) < MIN_POINTS:
        return float("nan")
    return float(np.polyfit(lx, ly, 1)[0])


def growth(points: list[dict]) -> dict:
    """Per axis: the fixed value of the other axis, the x values, and per stage (and "total", over those stages) its
    seconds and peak MiB at each x with the fitted exponents. A stage missing at some point (not run, from the cache)
    is left out of both."""
    report = {}
    for axis in AXES:
        series, fixed = axis_series(points, axis)
        if len({p[axis] for p in series}) < MIN_POINTS:
            continue
        x = [p[axis] for p in series]
        stage_names = [s for s in series[0]["stages"] if all(p["stages"].get(s) is not None for p in series)]
        compared = [{n: p["stages"][n] for n in stage_names} for p in series]
        stages = {}
        for stage in [*stage_names, "total"]:
            usages = [totals(c) if stage == "total" else c[stage] for c in compared]
            seconds, mib = [u["s"] for u in usages], [u["max_rss_mib"] for u in usages]
            stages[stage] = {
                "s": seconds,
                "max_rss_mib": mib,
                "time_exponent": exponent(x, seconds),
                "memory_exponent": exponent(x, mib),
            }
        report[axis] = {"fixed": fixed, "x": x, "stages": stages}
    return report


def markdown(report: dict, header: dict[str, str]) -> str:
    """One table per axis: a row per stage with its seconds at each x, the time exponent, peak MiB and its exponent."""
    lines = ["# How each stage's cost grows with the clip", ""]
    lines += [f"- {key}: {value}" for key, value in header.items()]
    lines += ["- exponent p: cost ~ x^p, the least-squares slope of log cost against log x", ""]
    for axis, found in report.items():
        other = next(a for a in AXES if a != axis)
        lines += [f"## Against {AXES[axis]} ({AXES[other]} {found['fixed']})", ""]
        columns = " | ".join(f"{x} s" for x in found["x"])
        lines += [f"| stage | {columns} | time p | peak MiB at {found['x'][-1]} | memory p |"]
        lines += ["|---|" + "---|" * (len(found["x"]) + 3)]
        for stage, figures in found["stages"].items():
            times = " | ".join(f"{s:.1f}" for s in figures["s"])
            time_p, memory_p = (_exponent_text(figures[k]) for k in ("time_exponent", "memory_exponent"))
            lines.append(f"| {stage} | {times} | {time_p} | {figures['max_rss_mib'][-1]:.0f} | {memory_p} |")
        lines.append("")
    if not report:
        lines.append("No axis has two sizes to compare: the scaling config needs scenes that differ in frames or long side.")
    return "\n".join(lines) + "\n"


def _exponent_text(p: float) -> str:
    """An exponent to two decimals, a flat cost's -0.00 (rounding of the fit) read as 0.00."""
    return f"{round(p, 2) + 0.0:.2f}"


def chart(report: dict) -> np.ndarray:
    """Log-log seconds against x, a panel per axis, a line per stage: (H,W,3) float RGB in [0, 1]."""
    height, width = PANEL
    panels = []
    text = dict(fontFace=cv2.FONT_HERSHEY_SIMPLEX, fontScale=0.35, color=(0, 0, 0), thickness=1, lineType=cv2.LINE_AA)
    for axis, found in report.items():
        image = np.full((height, width, 3), 255, np.uint8)
        lx = np.log10(np.asarray(found["x"], float))
        ly_all = np.log10(np.maximum(np.concatenate([f["s"] for f in found["stages"].values()]), MIN_COST))
        x_span, y_span = max(np.ptp(lx), MIN_LOG_SPAN), max(np.ptp(ly_all), MIN_LOG_SPAN)

        def to_px(x, y):
            px = PANEL_MARGIN + (x - lx.min()) / x_span * (width - 2 * PANEL_MARGIN)
            py = height - PANEL_MARGIN - (y - ly_all.min()) / y_span * (height - 2 * PANEL_MARGIN)
            return int(round(px)), int(round(py))

        cv2.rectangle(image, to_px(lx.min(), ly_all.min()), to_px(lx.max(), ly_all.max()), (200, 200, 200), 1)
        for index, (stage, figures) in enumerate(found["stages"].items()):
            ly = np.log10(np.maximum(np.asarray(figures["s"], float), MIN_COST))
            colour = (0, 0, 0) if stage == "total" else PALETTE[index % len(PALETTE)]
            points = np.array([to_px(a, b) for a, b in zip(lx, ly)], np.int32)
            cv2.polylines(image, [points], False, colour, 2 if stage == "total" else 1, cv2.LINE_AA)
            label = f"{stage} p={figures['time_exponent']:.2f}"
            cv2.putText(image, label, (points[-1][0] - 70, points[-1][1] - 3), **{**text, "color": colour})
        cv2.putText(image, f"seconds against {AXES[axis]} (log-log)", (6, 14), **text)
        for value, x in zip(found["x"], lx):
            cv2.putText(image, str(value), (to_px(x, ly_all.min())[0] - 8, height - PANEL_MARGIN + 14), **text)
        panels.append(image)
    if not panels:
        panels = [np.full((height, width, 3), 255, np.uint8)]
    return np.concatenate(panels, axis=1)[..., ::-1].astype(np.float32) / 255.0
