"""ablation: the paper's cumulative ablation (Table 4) on one scene -> ablation.md, ablation.json.

Each row adds one component to the one before: baseline (raw frames, random initial points,
no pose perturbation, no generated views), + smoke extraction, + point initialisation,
+ local pose perturbation, + multi-view supervision (the full method). Each row trains the
physical and visual particles with the config's settings and scores novel view and future
prediction against the ground truth, as the evaluate stage does.
"""

import json
import time

import numpy as np

from wildsmoke.asset.evaluation import gt_scores, render_predictions
from wildsmoke.config import stage_config, stage_configs
from wildsmoke.io.atomic import atomic_path
from wildsmoke.io.gt import read_gt
from wildsmoke.io.h5 import read_h5
from wildsmoke.io.provenance import make_provenance
from wildsmoke.io.runlog import progress, set_threads, start
from wildsmoke.io.scene import read_supervision
from wildsmoke.particles.gaussians import Switches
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

log = start(snakemake.log[0], "ablation", snakemake.output)
set_threads(snakemake.threads)
from wildsmoke.core.taichi_runtime import init  # noqa: E402  (after the log: taichi prints at start)

init(snakemake.threads)

physical_config, pbf_config = stage_configs(snakemake.params.physical, "physical", PhysicalConfig, "pbf", PBFConfig)
visual_config = stage_config(VisualConfig, dict(snakemake.params.visual), "visual")
train, total = snakemake.params.train, snakemake.params.total
(points,) = read_h5(snakemake.input.points, "points")
c2w, K = read_h5(snakemake.input.cameras, "c2w", "K")
gt = read_gt(snakemake.input.gt, ("smoke_input", "smoke_novel"), total, "the ablation")
truth_input, truth_novel = gt["smoke_input"].astype(np.float32), gt["smoke_novel"].astype(np.float32)

rows = []
with progress(len(ROWS) * 2 * total, "ablation") as bar:
    for name, switches in ROWS:
        began = time.perf_counter()
        supervision, fps = read_supervision(
            snakemake.input.smoke, snakemake.input.frames, snakemake.input.cameras, snakemake.input.views, train, switches
        )
        physical = train_physical(
            supervision, points, fps, physical_config, pbf_config, switches, total, on_frame=lambda t: bar.update(1)
        )
        visual = train_visual(
            supervision,
            points,
            physical.positions,
            physical.kernel_radius,
            visual_config,
            switches,
            total,
            on_frame=lambda t: bar.update(1),
        )
        height, width = supervision.images.shape[-2:]
        predictions = render_predictions(visual.frames, c2w, K, width, height)
        scores = gt_scores(predictions, truth_input, truth_novel, train)
        rows.append({"row": name, "switches": switches.__dict__, "scores": scores, "seconds": time.perf_counter() - began})
        log.info("%s: %s", name, json.dumps(scores))

lines = [
    f"# Cumulative ablation on {snakemake.wildcards.scene}",
    "",
    "PSNR (dB) / SSIM against the ground truth; each row adds one component to the row above.",
    "",
    "| | " + " | ".join(title for _, title in COLUMNS) + " | seconds |",
    "|---" * (len(COLUMNS) + 2) + "|",
]
for row in rows:
    cells = [
        f"{row['scores'][key]['psnr']:.2f} / {row['scores'][key]['ssim']:.3f}" if row["scores"][key]["frames"] else "no frames"
        for key, _ in COLUMNS
    ]
    lines.append(f"| {row['row']} | " + " | ".join(cells) + f" | {row['seconds']:.0f} |")
black = [f"{rows[-1]['scores'][key].get('black_psnr', float('nan')):.2f}" for key, _ in COLUMNS]
lines += ["", "All-black prediction PSNR for scale: " + ", ".join(f"{title} {b}" for (_, title), b in zip(COLUMNS, black)), ""]
provenance = make_provenance("ablation", dict(snakemake.params.items()), dict(snakemake.input.items()))
with atomic_path(snakemake.output.json) as tmp:
    tmp.write_text(json.dumps({"rows": rows, "provenance": provenance}, indent=2, sort_keys=True))
with atomic_path(snakemake.output.table) as tmp:
    tmp.write_text("\n".join(lines))
