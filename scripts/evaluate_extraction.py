"""evaluate_extraction: compare masks, opacity, smoke and background with the scene's gt.npz."""

import json

import numpy as np

from wildsmoke.core.imaging import resize_stack
from wildsmoke.core.metrics import extraction_metrics
from wildsmoke.io.atomic import atomic_path
from wildsmoke.io.gt import read_gt
from wildsmoke.io.h5 import read_attrs, read_h5
from wildsmoke.io.provenance import make_provenance
from wildsmoke.io.runlog import start

log = start(snakemake.log[0], "evaluate_extraction", snakemake.output, snakemake.threads)

(frames,) = read_h5(snakemake.input.frames, "frames")
(masks,) = read_h5(snakemake.input.masks, "masks")
smoke, alpha = read_h5(snakemake.input.smoke, "smoke", "alpha")
smoke_type = read_attrs(snakemake.input.masks)["smoke_type"]
background = read_h5(snakemake.input.background, "background")[0] if "background" in snakemake.input.keys() else None

gt = read_gt(snakemake.input.gt, ("alpha_input", "smoke_input", "background"), len(frames), "the extraction evaluation")
size = frames.shape[1:3]
gt_alpha = resize_stack(gt["alpha_input"].astype(np.float32), size)
gt_smoke = resize_stack(gt["smoke_input"].astype(np.float32), size)
gt_background = resize_stack(gt["background"], size).astype(np.float32) / 255.0

metrics = extraction_metrics(
    frames,
    masks,
    smoke,
    alpha,
    background,
    gt_alpha,
    gt_smoke,
    gt_background,
    snakemake.params.gt_alpha_threshold,
    snakemake.params.reference_frame,
)
metrics["smoke_type"] = smoke_type
log.info("%s", metrics)
provenance = make_provenance("evaluate_extraction", dict(snakemake.params.items()), dict(snakemake.input.items()))
with atomic_path(snakemake.output.metrics) as tmp:
    tmp.write_text(json.dumps({"metrics": metrics, "provenance": provenance}, indent=2, sort_keys=True))
