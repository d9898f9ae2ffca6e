"""The paper's cumulative ablation (Table 4): each row adds one component to the row before.

baseline (raw frames, random initial points, no pose perturbation, no generated views), then
+ smoke extraction, + point initialisation, + local pose perturbation, + multi-view supervision
(the full method). Each row trains the physical and visual particles and is scored against the
ground truth as the evaluate stage scores the asset. Pure numerics: the caller reads the data.
"""

import time
from collections.abc import Callable

import numpy as np

from wildsmoke.asset.evaluation import gt_scores, render_predictions
from wildsmoke.particles.gaussians import Supervision, Switches
from wildsmoke.particles.pbf.solver import PBFConfig
from wildsmoke.particles.physical import PhysicalConfig, train_physical
from wildsmoke.particles.visual import VisualConfig, train_visual

ROWS = [
    ("baseline", Switches(extraction=False, point_init=False, perturbation=False, multiview=False)),
    ("+ smoke extraction", Switches(extraction=True, point_init=False, perturbation=False, multiview=False)),
    ("+ point initialisation", Switches(extraction=True, point_init=True, perturbation=False, multiview=False)),
    ("+ local pose perturbation", Switches(extraction=True, point_init=True, perturbation=True, multiview=False)),
    ("+ multi-view supervision", Switches(extraction=True, point_init=True, perturbation=True, multiview=True)),
]
COLUMNS = [("novel_view", "novel view"), ("future_input_view", "future, input view"), ("future_novel_view", "future, novel view")]


def run_ablation(
    supervision_for: Callable[[Switches], tuple[Supervision, float]],
    points: np.ndarray,
    c2w: np.ndarray,
    k: np.ndarray,
    truth_input: np.ndarray,
    truth_novel: np.ndarray,
    train: int,
    configs: tuple[PhysicalConfig, PBFConfig, VisualConfig],
    on_frame: Callable[[int], object] | None = None,
    on_row: Callable[[dict], object] | None = None,
) -> list[dict]:
    """Every row of ROWS trained and scored: ``{"row", "switches", "scores", "seconds"}`` each.

    ``supervision_for(switches)`` gives the row's supervision and the clip's fps; points (N,3)
    the initial points; c2w (T,4,4), k (T,3,3) the input cameras; truth_* (T,H,W) the ground
    truth at the input and the novel view. ``on_frame`` is called after each trained frame
    (twice a frame: physical, then visual), ``on_row`` with each finished row.
    """
    physical_config, pbf_config, visual_config = configs
    total = len(truth_input)
    rows = []
    for name, switches in ROWS:
        began = time.perf_counter()
        supervision, fps = supervision_for(switches)
        physical = train_physical(supervision, points, fps, physical_config, pbf_config, switches, total, on_frame=on_frame)
        visual = train_visual(
            supervision, points, physical.positions, physical.kernel_radius, visual_config, switches, total, on_frame=on_frame
        )
        height, width = truth_input.shape[-2:]
        predictions = render_predictions(visual.frames, c2w, k, width, height)
        scores = gt_scores(predictions, truth_input, truth_novel, train)
        rows.append({"row": name, "switches": switches.__dict__, "scores": scores, "seconds": time.perf_counter() - began})
        if on_row is not None:
            on_row(rows[-1])
    return rows


def ablation_table(rows: list[dict], scene: str) -> str:
    """The rows as a Markdown table: PSNR / SSIM per column, seconds, and the all-black PSNR for scale."""
    lines = [
        f"# Cumulative ablation on {scene}",
        "",
        "PSNR (dB) / SSIM against the ground truth; each row adds one component to the row above.",
        "",
        "| | " + " | ".join(title for _, title in COLUMNS) + " | seconds |",
        "|---" * (len(COLUMNS) + 2) + "|",
    ]
    for row in rows:
        cells = [
            f"{row['scores'][key]['psnr']:.2f} / {row['scores'][key]['ssim']:.3f}"
            if row["scores"][key]["frames"]
            else "no frames"
            for key, _ in COLUMNS
        ]
        lines.append(f"| {row['row']} | " + " | ".join(cells) + f" | {row['seconds']:.0f} |")
    black = [f"{rows[-1]['scores'][key].get('black_psnr', float('nan')):.2f}" for key, _ in COLUMNS]
    lines += [
        "",
        "All-black prediction PSNR for scale: " + ", ".join(f"{title} {b}" for (_, title), b in zip(COLUMNS, black)),
        "",
    ]
    return "\n".join(lines)
