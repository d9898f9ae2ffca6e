"""cost: every stage log of a scene -> results/{scene}/cost.md, cost.json and the chart cost.png."""

import json
import os

from wildsmoke.io.atomic import atomic_path
from wildsmoke.io.png import write_png
from wildsmoke.io.provenance import make_provenance, measurement_origin
from wildsmoke.io.runlog import logged_usage, start
from wildsmoke.suite.cost import chart, markdown, totals

log = start(snakemake.log[0], "cost", snakemake.output, snakemake.threads)

scene = snakemake.wildcards.scene
stages = {stage: logged_usage(path) for stage, path in snakemake.params.logs.items()}
header = measurement_origin(snakemake.params.repo)
del header["machine"]  # this report's machine; the stages name their own
log.info("%s: %s", scene, totals(stages))
logs = {stage: path for stage, path in snakemake.params.logs.items() if os.path.isfile(path)}
provenance = make_provenance("cost", dict(snakemake.params.items()), logs)
with atomic_path(snakemake.output.table) as tmp:
    tmp.write_text(markdown(scene, stages, header))
with atomic_path(snakemake.output.json) as tmp:
    report = {"stages": stages, "keys": snakemake.params.job_keys, "totals": totals(stages), "header": header}
    tmp.write_text(json.dumps({**report, "provenance": provenance}, indent=2))
write_png(snakemake.output.chart, chart(scene, stages), provenance)
