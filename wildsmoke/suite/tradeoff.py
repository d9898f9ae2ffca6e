"""Accuracy against time: each point of the trade-off a scene run with its own settings; the Pareto front.

Pure: the inputs are each point's metrics (``metrics.json``'s ``metrics``) and stage costs
(``cost.json``'s ``stages``, :mod:`wildsmoke.suite.cost`); the outputs rows, a markdown table,
CSV text and a chart. A point's time is the wall seconds of every stage from the video to the
exported asset, one after another (NOT_TIMED left out: the simulations are the artist's, the
evaluation is ours). A stage a point shares with another point of its base scene may come from the
between-workflow cache with no usage logged; it then costs what it cost the point that ran the
same job (the same settings for it and for every stage before it).
"""

from __future__ import annotations

import cv2
import numpy as np

from wildsmoke.suite.cost import PALETTE

# The scores plotted against time: (metrics.json key, chart title).
SCORES = (("novel_view", "novel view PSNR dB"), ("future_novel_view", "future, novel view PSNR dB"))
PANEL = (300, 420)  # (H, W) px of one score's chart
PANEL_MARGIN = 40  # px
MIN_SPAN = 1e-6  # a chart axis spans at least this (seconds or dB), so one point or equal ones do not divide by zero
MIN_SECONDS = 1e-3  # the time axis is logarithmic: seconds are floored here before the log
NOT_TIMED = ("simulate_", "evaluate")  # stages (prefixes) that are not part of making the asset


def point_seconds(point: dict, group: list[dict]) -> tuple[float, list[str]]:
    """Wall seconds of the point's stages but NOT_TIMED's, and the stages timed by another point.

    ``point`` and each of ``group`` (the points of its base scene): ``{"name", "stages", "keys"}``,
    ``keys[stage]`` naming the settings of that stage and of every stage before it. A stage the
    cache served (no usage) is timed by a point of the group that ran it with the same key: the
    same job. One that no such point logged is an error naming it.
    """
    total, borrowed = 0.0, []
    for stage, usage in point["stages"].items():
        if stage.startswith(NOT_TIMED):
            continue
        if usage is None:
            same = [p for p in group if p["keys"].get(stage) == point["keys"][stage] and p["stages"].get(stage)]
            if not same:
                raise ValueError(
                    f"trade-off: stage {stage} of {point['name']} logged no usage, nor did any run of the same job; "
                    f"rerun it without --cache, or delete its log and rerun it"
                )
            usage = same[0]["stages"][stage]
            borrowed.append(f"{stage} from {same[0]['name']}")
        total += usage["s"]
    return total, borrowed


def pareto(rows: list[dict], score: str) -> set[str]:
    """Names of the rows no other row of the same base beats: at most the time and at least the score, one strictly."""
    front = set()
    for row in rows:
        peers = [r for r in rows if r["base"] == row["base"] and r is not row]
        beaten = any(
            p["seconds"] <= row["seconds"] and p[score] >= row[score] and (p["seconds"] < row["seconds"] or p[score] > row[score])
            for p in peers
        )
        if not beaten:
            front.add(row["name"])
    return front


def tradeoff_rows(points: list[dict]) -> list[dict]:
    """``points``: ``[{"name", "base", "point", "metrics", "stages", "keys"}]`` (:func:`point_seconds`), each
    base scene's own point named "default". Rows: name, base, point, seconds, each score's PSNR and SSIM,
    whether on the novel-view front, and the time relative to the base's default point."""
    if not points:
        raise ValueError("trade-off: no points; give config `tradeoff` (bench/tradeoff.yaml) with its base scenes")
    rows = []
    for p in points:
        seconds, borrowed = point_seconds(p, [q for q in points if q["base"] == p["base"]])
        row = {"name": p["name"], "base": p["base"], "point": p["point"], "seconds": seconds, "borrowed": borrowed}
        for score, _ in SCORES:
            row[score] = float(p["metrics"][score]["psnr"])
            row[f"{score}_ssim"] = float(p["metrics"][score]["ssim"])
        rows.append(row)
    front = pareto(rows, SCORES[0][0])
    for row in rows:
        default = next(r for r in rows if r["name"] == row["base"])
        row["front"] = row["name"] in front
        row["time_vs_default"] = row["seconds"] / max(default["seconds"], MIN_SECONDS)
        row["novel_vs_default_db"] = row[SCORES[0][0]] - default[SCORES[0][0]]
    return rows


CSV_COLUMNS = ("base", "point", "seconds", "time_vs_default", *(s for s, _ in SCORES), "novel_vs_default_db", "front")


def csv_text(rows: list[dict]) -> str:
    """The rows as CSV, the columns of CSV_COLUMNS."""
    lines = [",".join(CSV_COLUMNS)]
    for row in rows:
        cells = [f"{row[c]:.3f}" if isinstance(row[c], float) else str(row[c]) for c in CSV_COLUMNS]
        lines.append(",".join(cells))
    return "\n".join(lines) + "\n"


def markdown(rows: list[dict], points: dict[str, dict], header: dict[str, str]) -> str:
    """A table per base scene, fastest first: time, against default, the scores, the front; then what each point sets."""
    lines = ["# Accuracy against time", ""]
    lines += [f"- {key}: {value}" for key, value in header.items()]
    lines += [
        "- time: wall seconds of the stages from the video to the exported asset, one after another",
        "  (simulations and evaluation left out); front: no other point of the scene is as fast and as good",
        "  on the novel view",
        "",
    ]
    for base in dict.fromkeys(r["base"] for r in rows):
        lines += [
            f"## {base}",
            "",
            "| point | seconds | x default | novel view dB / SSIM | future, novel view dB / SSIM | front |",
        ]
        lines.append("|---|---|---|---|---|---|")
        for row in sorted((r for r in rows if r["base"] == base), key=lambda r: r["seconds"]):
            scores = " | ".join(f"{row[s]:.2f} / {row[f'{s}_ssim']:.3f}" for s, _ in SCORES)
            mark = "yes" if row["front"] else ""
            lines.append(f"| {row['point']} | {row['seconds']:.0f} | {row['time_vs_default']:.2f} | {scores} | {mark} |")
        lines.append("")
    lines += ["## The points", ""]
    lines += [f"- {name}: {points[name] or 'the base scene as it is'}" for name in points]
    borrowed = [f"{r['name']} ({', '.join(r['borrowed'])})" for r in rows if r["borrowed"]]
    if borrowed:
        lines += ["", "Stages served by the cache, timed by the point that ran the same job: " + "; ".join(borrowed)]
    return "\n".join(lines) + "\n"


def chart(rows: list[dict]) -> np.ndarray:
    """Each score against log time, a panel per score, a colour per base scene, the front joined by a line,
    each point labelled: (H,W,3) float RGB in [0, 1]."""
    height, width = PANEL
    text = dict(fontFace=cv2.FONT_HERSHEY_SIMPLEX, fontScale=0.35, color=(0, 0, 0), thickness=1, lineType=cv2.LINE_AA)
    lx_all = np.log10(np.maximum([r["seconds"] for r in rows], MIN_SECONDS))
    bases = list(dict.fromkeys(r["base"] for r in rows))
    panels = []
    for score, title in SCORES:
        image = np.full((height, width, 3), 255, np.uint8)
        y_all = np.asarray([r[score] for r in rows], float)
        x_span, y_span = max(np.ptp(lx_all), MIN_SPAN), max(np.ptp(y_all), MIN_SPAN)

        def to_px(lx, y):
            px = PANEL_MARGIN + (lx - lx_all.min()) / x_span * (width - 2 * PANEL_MARGIN)
            py = height - PANEL_MARGIN - (y - y_all.min()) / y_span * (height - 2 * PANEL_MARGIN)
            return int(round(px)), int(round(py))

        cv2.rectangle(image, to_px(lx_all.min(), y_all.min()), to_px(lx_all.max(), y_all.max()), (200, 200, 200), 1)
        front = pareto(rows, score)
        for index, base in enumerate(bases):
            colour = PALETTE[index % len(PALETTE)]
            mine = sorted((r for r in rows if r["base"] == base), key=lambda r: r["seconds"])
            on_front = [to_px(np.log10(max(r["seconds"], MIN_SECONDS)), r[score]) for r in mine if r["name"] in front]
            if len(on_front) > 1:
                cv2.polylines(image, [np.array(on_front, np.int32)], False, colour, 1, cv2.LINE_AA)
            for row in mine:
                centre = to_px(np.log10(max(row["seconds"], MIN_SECONDS)), row[score])
                cv2.circle(image, centre, 4, colour, -1 if row["name"] in front else 1, cv2.LINE_AA)
                cv2.putText(image, row["point"], (centre[0] + 5, centre[1] - 4), **{**text, "color": colour})
            cv2.putText(image, base, (PANEL_MARGIN + 110 * index, height - 8), **{**text, "color": colour})
        cv2.putText(image, f"{title} against seconds (log)", (6, 14), **text)
        for value in (lx_all.min(), lx_all.max()):
            cv2.putText(image, f"{10**value:.0f} s", (to_px(value, y_all.min())[0] - 10, height - PANEL_MARGIN + 14), **text)
        for value in (y_all.min(), y_all.max()):
            cv2.putText(image, f"{value:.1f}", (4, to_px(lx_all.min(), value)[1] + 4), **text)
        panels.append(image)
    return np.concatenate(panels, axis=1)[..., ::-1].astype(np.float32) / 255.0
