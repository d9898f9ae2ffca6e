"""scaling: every suite scene's cost.json -> results/scaling/scaling.md, .json and the log-log chart .png."""

import json

from wildsmoke.io.atomic import atomic_path
from wildsmoke.io.png import write_png
from wildsmoke.io.provenance import make_provenance, measurement_origin
from wildsmoke.io.runlog import start
from wildsmoke.suite.scaling import chart, growth, markdown

log = start(snakemake.log[0], "scaling", snakemake.output, snakemake.threads)

points = []
for name, path in zip(snakemake.params.scenes, snakemake.input.costs):
    with open(path) as handle:
        points.append({"scene": name, **snakemake.params.sizes[name], "stages": json.load(handle)["stages"]})
report = growth(points)
header = {**measurement_origin(snakemake.params.repo), "scenes": ", ".join(snakemake.params.scenes)}
machines = sorted({u["machine"] for p in points for u in p["stages"].values() if u is not None})
header["machine"] = "; ".join(machines) or "none logged"  # where the stages ran (more than one: not comparable)
provenance = make_provenance("scaling", dict(snakemake.params.items()), dict(zip(snakemake.params.scenes, snakemake.input.costs)))
log.info("%s", {axis: {s: f["time_exponent"] for s, f in found["stages"].items()} for axis, found in report.items()})
with atomic_path(snakemake.output.table) as tmp:
    tmp.write_text(markdown(report, header))
with atomic_path(snakemake.output.json) as tmp:
    tmp.write_text(json.dumps({"header": header, "growth": report, "points": points, "provenance": provenance}, indent=2))
write_png(snakemake.output.chart, chart(report), provenance)
