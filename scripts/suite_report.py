"""suite_report: the suite's per-scene figures, mean and worst -> results/suite/{report}.md and .json."""

import json

from wildsmoke.io.atomic import atomic_path
from wildsmoke.io.provenance import measurement_origin
from wildsmoke.io.runlog import start
from wildsmoke.suite.report import QUARTER_MIN_FRAMES, markdown, quarter_ious, table

log = start(snakemake.log[0], "suite_report", snakemake.output, snakemake.threads)

stages = tuple(snakemake.params.stages)
names = list(snakemake.params.scenes)
scenes = {name: {} for name in names}
for stage in stages:
    for name, path in zip(names, snakemake.input[stage]):
        with open(path) as handle:
            scenes[name][stage] = json.load(handle)["metrics"]
report = table(scenes, stages)
settings = snakemake.params.settings
quarters = {
    name: quarter_ious(scenes[name]["extraction"]["mask_iou_per_frame"])
    for name in names
    if settings[name]["frames"] >= QUARTER_MIN_FRAMES and "mask_iou_per_frame" in scenes[name]["extraction"]
}


header = {**measurement_origin(snakemake.params.repo), "scenes": str(len(names))}
log.info("%s", header)
with atomic_path(snakemake.output.table) as tmp:
    tmp.write_text(markdown(snakemake.params.title, report, settings, quarters, header))
with atomic_path(snakemake.output.json) as tmp:
    tmp.write_text(
        json.dumps(
            {"header": header, "report": report, "quarters": quarters, "settings": settings, "metrics": scenes},
            indent=2,
            sort_keys=True,
        )
    )
