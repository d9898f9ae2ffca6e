"""scaling: every suite scene's cost.json -> results/scaling/scaling.md, .json and the log-log chart .png."""

import json

from wildsmoke.io.atomic import atomic_path
from wildsmoke.io.png import write_png
from wildsmoke.io.provenance import measurement_origin
from wildsmoke.io.runlog import start
from wildsmoke.suite.scaling import chart, growth, markdown

log = start(snakemake.log[0], "scaling", snakemake.output, snakemake.threads)

points = []
for name, path in zip(snakemake.params.scenes, snakemake.input.costs):
    with open(path) as handle:
        points.append({"scene": name, **snakemake.params.sizes[name], "stages": json.load(handle)["stages"]})
report = growth(points)
header = {**measurement_origin(snakemake.params.repo), "scenes": ", ".join(snakemake.params.scenes)}
del header["machine"]  # the stages name their own, in each scene's cost.md
log.info("%s", {axis: {s: f["time_exponent"] for s, f in found["stages"].items()} for axis, found in report.items()})
with atomic_path(snakemake.output.table) as tmp:
    tmp.write_text(markdown(report, header))
with atomic_path(snakemake.output.json) as tmp:
    tmp.write_text(json.dumps({"header": header, "growth": report, "points": points}, indent=2))
write_png(snakemake.output.chart, chart(report))
