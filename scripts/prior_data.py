"""prior_data: plumes simulated and rendered by the project -> results/prior/prior_data.h5 (view-prior training pairs)."""

import dataclasses

import numpy as np

from wildsmoke.config import stage_config
from wildsmoke.core.preview import as_rgb
from wildsmoke.io.h5 import write_h5
from wildsmoke.io.png import write_png
from wildsmoke.io.provenance import make_provenance
from wildsmoke.io.runlog import progress, start
from wildsmoke.views.prior_data import PriorDataConfig, make_samples

PREVIEW_SAMPLES = 4  # rows of the preview: input frame t, then the views at each offset

log = start(snakemake.log[0], "prior_data", snakemake.output, snakemake.threads)
config = stage_config(PriorDataConfig, snakemake.params.settings, "prior")
with progress(config.plumes, "simulating and rendering plumes") as bar:
    samples = make_samples(config, progress=bar.update)
arrays = {field.name: getattr(samples, field.name) for field in dataclasses.fields(samples)}
log.info(
    "%d samples of %d plumes at %d px, %d offsets; mean input opacity %.3f",
    len(samples.plume),
    config.plumes,
    config.size,
    len(samples.offsets),
    float(samples.input_alpha.mean()),
)
provenance = make_provenance("prior_data", dict(snakemake.params.items()), {})
write_h5(snakemake.output.data, arrays, provenance, kind="prior_data.h5")
shown = np.linspace(0, len(samples.plume) - 1, min(PREVIEW_SAMPLES, len(samples.plume))).round().astype(int)
rows = [np.concatenate([samples.input_smoke[i, 1], *samples.view_smoke[i]], axis=1) for i in shown]
write_png(snakemake.output.preview, as_rgb(np.concatenate(rows, axis=0)), provenance)
