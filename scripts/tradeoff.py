"""tradeoff: every trade-off point's cost.json and metrics.json -> results/tradeoff/tradeoff.md, .csv, .json and .png."""

import json

from wildsmoke.io.atomic import atomic_path
from wildsmoke.io.png import write_png
from wildsmoke.io.provenance import make_provenance, measurement_origin
from wildsmoke.io.runlog import start
from wildsmoke.suite.tradeoff import chart, csv_text, markdown, tradeoff_rows

log = start(snakemake.log[0], "tradeoff", snakemake.output, snakemake.threads)

points = []
for entry, cost_path, metrics_path in zip(snakemake.params.points, snakemake.input.costs, snakemake.input.metrics):
    with open(cost_path) as a, open(metrics_path) as b:
        cost, metrics = json.load(a), json.load(b)["metrics"]
    points.append({**entry, "stages": cost["stages"], "keys": cost["keys"], "metrics": metrics})
rows = tradeoff_rows(points)
header = measurement_origin(snakemake.params.repo)
machines = sorted({u["machine"] for p in points for u in p["stages"].values() if u is not None})
header["machine"] = "; ".join(machines) or "none logged"
named = {p["name"]: snakemake.params.settings[p["name"]] for p in snakemake.params.points}
provenance = make_provenance("tradeoff", dict(snakemake.params.items()), dict(zip(named, snakemake.input.costs)))
for row in rows:
    log.info("%s: %.0f s, novel view %.2f dB", row["name"], row["seconds"], row["novel_view"])
with atomic_path(snakemake.output.table) as tmp:
    tmp.write_text(markdown(rows, named, header))
with atomic_path(snakemake.output.csv) as tmp:
    tmp.write_text(csv_text(rows))
with atomic_path(snakemake.output.json) as tmp:
    tmp.write_text(json.dumps({"header": header, "rows": rows, "points": named, "provenance": provenance}, indent=2))
write_png(snakemake.output.chart, chart(rows), provenance)
