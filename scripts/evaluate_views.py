"""evaluate_views: novel views against the GT density rendered at the same cameras -> view_metrics.json.

How they are compared: wildsmoke/views/evaluation.py.
"""

import json

import numpy as np

from wildsmoke.io.atomic import atomic_path
from wildsmoke.io.gt import read_gt
from wildsmoke.io.h5 import read_attrs, read_h5
from wildsmoke.io.provenance import make_provenance
from wildsmoke.io.runlog import progress, start
from wildsmoke.views.evaluation import evaluate_views

log = start(snakemake.log[0], "evaluate_views", snakemake.output, snakemake.threads)

images, alpha, view_c2w, offsets = read_h5(snakemake.input.views, "images", "alpha", "c2w", "azimuth_deg")
(c2w,) = read_h5(snakemake.input.cameras, "c2w")
smoke, smoke_alpha = read_h5(snakemake.input.smoke, "smoke", "alpha")
total, count = images.shape[:2]
frames = np.arange(0, total, snakemake.params.frame_stride)
names = ("c2w", "density", "grid_lo", "voxel", "sigma_scale", "video", "K", "smoke_input")
gt = read_gt(snakemake.input.gt, names, total, "the view evaluation")
offsets = tuple(float(o) for o in offsets)
with progress(len(frames) * count, "rendering GT views") as bar:
    metrics, alignment = evaluate_views(images, alpha, view_c2w, offsets, c2w, smoke, smoke_alpha, gt, frames, bar.update)
log.info("%s", alignment)
metrics["views_backend"] = read_attrs(snakemake.input.views)["backend"]
metrics["cameras_backend"] = read_attrs(snakemake.input.cameras)["backend"]
log.info("%s", json.dumps(metrics))
provenance = make_provenance("evaluate_views", dict(snakemake.params.items()), dict(snakemake.input.items()))
with atomic_path(snakemake.output.metrics) as tmp:
    tmp.write_text(json.dumps({"metrics": metrics, "provenance": provenance}, indent=2, sort_keys=True))
