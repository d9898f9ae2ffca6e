"""ablation: the paper's cumulative ablation (Table 4) on one scene -> ablation.md, ablation.json.

The rows and their scoring: wildsmoke/particles/ablation.py.
"""

import json

from wildsmoke.config import stage_config, stage_configs
from wildsmoke.io.atomic import atomic_path
from wildsmoke.io.gt import read_gt_smoke
from wildsmoke.io.h5 import read_h5
from wildsmoke.io.provenance import make_provenance
from wildsmoke.io.runlog import progress, start
from wildsmoke.io.scene import read_supervision
from wildsmoke.particles.ablation import ROWS, ablation_table, run_ablation
from wildsmoke.particles.pbf.solver import PBFConfig
from wildsmoke.particles.physical import PhysicalConfig
from wildsmoke.particles.visual import VisualConfig

log = start(snakemake.log[0], "ablation", snakemake.output, snakemake.threads)
from wildsmoke.core.taichi_runtime import init  # noqa: E402  (after the log: taichi prints at start)

init(snakemake.threads)

physical_config, pbf_config = stage_configs(snakemake.params.physical, "physical", PhysicalConfig, "pbf", PBFConfig)
visual_config = stage_config(VisualConfig, dict(snakemake.params.visual), "visual")
train, total = snakemake.params.train, snakemake.params.total
(points,) = read_h5(snakemake.input.points, "points")
c2w, K = read_h5(snakemake.input.cameras, "c2w", "K")
gt = read_gt_smoke(snakemake.input.gt, total, "the ablation")
inputs = snakemake.input


def supervision_for(switches):
    return read_supervision(inputs.smoke, inputs.frames, inputs.cameras, inputs.views, train, switches)


with progress(len(ROWS) * 2 * total, "ablation") as bar:
    rows = run_ablation(
        supervision_for, points, c2w, K, gt["smoke_input"], gt["smoke_novel"], train,
        (physical_config, pbf_config, visual_config), on_frame=lambda t: bar.update(1),
        on_row=lambda row: log.info("%s: %s", row["row"], json.dumps(row["scores"])),
    )  # fmt: skip
provenance = make_provenance("ablation", dict(snakemake.params.items()), dict(snakemake.input.items()))
with atomic_path(snakemake.output.json) as tmp:
    tmp.write_text(json.dumps({"rows": rows, "provenance": provenance}, indent=2, sort_keys=True))
with atomic_path(snakemake.output.table) as tmp:
    tmp.write_text(ablation_table(rows, snakemake.wildcards.scene))
