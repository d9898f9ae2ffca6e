"""prior_model: the view prior trained on results/prior/prior_data.h5 -> results/prior/view_prior.pt (+ scores,
loss curve). How: wildsmoke/views/prior_model.py; the weights shipped in wildsmoke/views/weights/ are this file's."""

import dataclasses
import json
import time

import numpy as np

from wildsmoke.config import stage_config
from wildsmoke.core.metrics import psnr_of_mse
from wildsmoke.core.preview import curve
from wildsmoke.io.atomic import atomic_path
from wildsmoke.io.h5 import read_h5
from wildsmoke.io.png import write_png
from wildsmoke.io.provenance import make_provenance
from wildsmoke.io.runlog import progress, start
from wildsmoke.views.prior_data import PriorSamples, builtin_views
from wildsmoke.views.prior_model import PriorModelConfig, held_out_rows, save_prior, train_prior, training_set

LOSS_SMOOTHING_STEPS = 50  # the loss curve's moving average (steps)

log = start(snakemake.log[0], "prior_model", snakemake.output, snakemake.threads)
config = stage_config(PriorModelConfig, snakemake.params.settings, "prior_model")
names = [field.name for field in dataclasses.fields(PriorSamples)]
samples = PriorSamples(**dict(zip(names, read_h5(snakemake.input.data, *names))))
began = time.perf_counter()
base_smoke, base_alpha = builtin_views(samples)
log.info("built-in views of %d samples: %.1f s", len(samples.plume), time.perf_counter() - began)
data = training_set(samples, base_smoke, base_alpha)
began = time.perf_counter()
with progress(config.steps, "training the view prior") as bar:
    model, curves, scores = train_prior(data, config, progress=bar.update, log=log.info)
seconds = time.perf_counter() - began
held = held_out_rows(data.plume, config.held_out_plumes)
summary = {
    "training_seconds": seconds,
    "parameters": int(sum(p.numel() for p in model.parameters())),
    "training_views": int((~held).sum()),
    "held_out_views": int(held.sum()),
    "held_out_psnr_db": {
        f"{offset:g}": dict(zip(("prior_smoke", "prior_alpha", "builtin_smoke", "builtin_alpha"), map(psnr_of_mse, mse)))
        for offset, mse in scores.items()
    },
    "final_loss": float(curves["loss"][-1]),
}
log.info("%s", json.dumps(summary))
provenance = make_provenance("prior_model", dict(snakemake.params.items()), dict(snakemake.input.items()))
provenance["summary"] = summary
with atomic_path(snakemake.output.weights) as tmp:
    save_prior(tmp, model, config, provenance)
with atomic_path(snakemake.output.scores) as tmp:
    tmp.write_text(
        json.dumps({"summary": summary, "curves": {k: v.tolist() for k, v in curves.items()}, "provenance": provenance}, indent=2)
    )
window = min(LOSS_SMOOTHING_STEPS, len(curves["loss"]))
smoothed = np.convolve(curves["loss"], np.ones(window) / window, mode="valid")
write_png(snakemake.output.curve, curve(smoothed.tolist()), provenance)
