"""prior_model: the view prior trained on results/prior/prior_data.h5 -> results/prior/view_prior.pt (+ scores,
loss curve). How: wildsmoke/views/prior_model.py; the weights shipped in wildsmoke/views/weights/ are this file's."""

import dataclasses
import json
import time

import numpy as np

from wildsmoke.config import stage_config
from wildsmoke.core.preview import curve
from wildsmoke.io.atomic import atomic_path
from wildsmoke.io.h5 import read_h5
from wildsmoke.io.png import write_png
from wildsmoke.io.provenance import make_provenance
from wildsmoke.io.runlog import progress, start
from wildsmoke.views.prior_data import PriorSamples, builtin_views
from wildsmoke.views.prior_model import PriorModelConfig, mean_squared_errors, save_prior, train_prior, training_set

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
    model, curves = train_prior(data, config, progress=bar.update, log=log.info)
seconds = time.perf_counter() - began
held = np.unique(data.plume)[-config.held_out_plumes :] if config.held_out_plumes else []
scores = mean_squared_errors(model, data.subset(np.isin(data.plume, held))) if len(held) else {}


def db(mse: float) -> float:
    return float(-10.0 * np.log10(max(mse, 1e-12)))  # PSNR (peak 1) of a mean squared error floored at 1e-12 (120 dB)


summary = {
    "training_seconds": seconds,
    "parameters": int(sum(p.numel() for p in model.parameters())),
    "training_views": int((~np.isin(data.plume, held)).sum()),
    "held_out_views": int(np.isin(data.plume, held).sum()),
    "held_out_psnr_db": {
        f"{offset:g}": {"prior_smoke": db(s[0]), "prior_alpha": db(s[1]), "builtin_smoke": db(s[2]), "builtin_alpha": db(s[3])}
        for offset, s in scores.items()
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
smoothed = np.convolve(curves["loss"], np.ones(min(50, len(curves["loss"]))) / min(50, len(curves["loss"])), mode="valid")
write_png(snakemake.output.curve, curve(smoothed.tolist()), provenance)
