"""What each stage of a scene cost, as the paper's Table 6: wall and CPU time, peak memory. Dicts in, text and images out.

The figures come from the usage line each stage script ends its log with
(``wildsmoke.io.runlog.logged_usage``: ``{"s", "cpu_s", "threads", "max_rss_mib", "machine"}``).
A stage without one (its result taken from the between-workflow cache, so no script ran, or
its log deleted) is listed with no figures and left out of the totals.
"""

from __future__ import annotations

import cv2
import numpy as np

# A wall time at or below this counts as none: CPU / wall is not taken over it (a stage that took no time uses no cores).
MIN_WALL_S = 1e-6
CHART_WIDTH = 720  # px
LABEL_WIDTH = 90  # px, left of the bars
LEGEND_COLUMNS = 4
CHART_MARGIN = 24  # px
BAR_HEIGHT = 34  # px, the wall-time and the CPU-time bar
LEGEND_ROW = 16  # px per legend line
# Stage colours (BGR for OpenCV), taken in turn: Tableau 10.
PALETTE = (
    (180, 119, 31), (14, 127, 255), (44, 160, 44), (40, 39, 214), (189, 103, 148),
    (75, 86, 140), (194, 119, 227), (127, 127, 127), (34, 189, 188), (207, 190, 23),
)  # fmt: skip


def cores_busy(usage: dict) -> float:
    """CPU seconds per wall second of one stage (1.0: one core busy throughout); 0 for a stage that took no time."""
    return usage["cpu_s"] / usage["s"] if usage["s"] > MIN_WALL_S else 0.0


def totals(stages: dict[str, dict | None]) -> dict[str, float]:
    """Sums over the stages that ran: wall and CPU seconds (the stages one after another), the largest peak MiB."""
    ran = [u for u in stages.values() if u is not None]
    return {
        "s": float(sum(u["s"] for u in ran)),
        "cpu_s": float(sum(u["cpu_s"] for u in ran)),
        "max_rss_mib": float(max((u["max_rss_mib"] for u in ran), default=0.0)),
    }


def markdown(scene: str, stages: dict[str, dict | None], header: dict[str, str]) -> str:
    """The cost table of one scene: a row per stage in pipeline order, its share of the wall time, the total."""
    whole = totals(stages)
    machines = sorted({u["machine"] for u in stages.values() if u is not None})
    lines = [f"# What scene {scene} cost, stage by stage", ""]
    lines += [f"- {key}: {value}" for key, value in header.items()]
    lines.append(f"- stages ran on: {'; '.join(machines) if machines else 'none logged (every result from the cache)'}")
    lines += [
        "- wall and CPU time from each stage's log; CPU / wall is how many cores the stage kept busy;",
        "  peak memory is the stage's largest resident set. The total adds the stages one after another,",
        "  as `--cores 1` runs them; `--cores 2` overlaps independent stages.",
        "",
        "| stage | wall s | share | CPU s | CPU / wall | threads | peak MiB |",
        "|---|---|---|---|---|---|---|",
    ]
    for stage, usage in stages.items():
        if usage is None:
            lines.append(f"| {stage} | no usage logged (from the cache, or the log is gone) | – | – | – | – | – |")
            continue
        share = usage["s"] / whole["s"] if whole["s"] > MIN_WALL_S else 0.0
        lines.append(
            f"| {stage} | {usage['s']:.1f} | {share:.0%} | {usage['cpu_s']:.1f} | {cores_busy(usage):.2f} | "
            f"{usage['threads']} | {usage['max_rss_mib']:.0f} |"
        )
    busy, peak = cores_busy(whole), whole["max_rss_mib"]
    lines.append(f"| **total** | {whole['s']:.1f} | 100% | {whole['cpu_s']:.1f} | {busy:.2f} | – | {peak:.0f} |")
    return "\n".join(lines) + "\n"


def chart(scene: str, stages: dict[str, dict | None]) -> np.ndarray:
    """Two stacked bars, wall and CPU seconds, one segment per stage that ran, with a legend: (H,W,3) float RGB in [0, 1]."""
    ran = {stage: u for stage, u in stages.items() if u is not None}
    width = CHART_WIDTH
    legend_top = CHART_MARGIN * 2 + 2 * (BAR_HEIGHT + CHART_MARGIN)
    legend_rows = -(-len(ran) // LEGEND_COLUMNS)
    image = np.full((legend_top + LEGEND_ROW * legend_rows + CHART_MARGIN, width, 3), 255, np.uint8)
    whole = totals(ran)
    longest = max(whole["s"], whole["cpu_s"], MIN_WALL_S)
    span = width - 2 * CHART_MARGIN - LABEL_WIDTH
    text = dict(fontFace=cv2.FONT_HERSHEY_SIMPLEX, fontScale=0.4, color=(0, 0, 0), thickness=1, lineType=cv2.LINE_AA)
    cv2.putText(image, f"{scene}: seconds per stage", (CHART_MARGIN, CHART_MARGIN), **text)
    for row, (key, name) in enumerate((("s", "wall"), ("cpu_s", "CPU"))):
        top = CHART_MARGIN * 2 + row * (BAR_HEIGHT + CHART_MARGIN)
        cv2.putText(image, f"{name} {whole[key]:.0f} s", (CHART_MARGIN, top + BAR_HEIGHT // 2 + 4), **text)
        left = float(CHART_MARGIN + LABEL_WIDTH)
        for index, usage in enumerate(ran.values()):
            right = left + usage[key] / longest * span
            colour = PALETTE[index % len(PALETTE)]
            cv2.rectangle(image, (round(left), top), (max(round(left), round(right) - 1), top + BAR_HEIGHT), colour, -1)
            left = right
    for index, (stage, usage) in enumerate(ran.items()):
        x = CHART_MARGIN + (index % LEGEND_COLUMNS) * ((width - 2 * CHART_MARGIN) // LEGEND_COLUMNS)
        y = legend_top + LEGEND_ROW * (index // LEGEND_COLUMNS)
        cv2.rectangle(image, (x, y - 9), (x + 10, y + 1), PALETTE[index % len(PALETTE)], -1)
        cv2.putText(image, f"{stage} {usage['s']:.0f} s", (x + 14, y), **text)
    return image[..., ::-1].astype(np.float32) / 255.0
