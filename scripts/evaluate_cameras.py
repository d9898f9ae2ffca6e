"""evaluate_cameras: cameras and points against the scene's gt.npz -> camera_metrics.json."""

import json

import numpy as np

from wildsmoke.cameras.evaluation import evaluate_cameras
from wildsmoke.io.atomic import atomic_path
from wildsmoke.io.gt import read_gt
from wildsmoke.io.h5 import read_attrs, read_h5
from wildsmoke.io.provenance import make_provenance
from wildsmoke.io.runlog import start

log = start(snakemake.log[0], "evaluate_cameras", snakemake.output, snakemake.threads)

c2w, K = read_h5(snakemake.input.cameras, "c2w", "K")
(points,) = read_h5(snakemake.input.points, "points")
attrs = read_attrs(snakemake.input.cameras)
gt = read_gt(snakemake.input.gt, ("c2w", "K", "density", "grid_lo", "voxel", "video"), len(c2w), "the camera evaluation")
gt_height, gt_width = gt["video"].shape[1:3]
gt_c2w, gt_K = gt["c2w"], gt["K"].astype(np.float64)
density, grid_lo, voxel = gt["density"].astype(np.float32), gt["grid_lo"], float(gt["voxel"])
scale = np.diag([attrs["width"] / gt_width, attrs["height"] / gt_height, 1.0])
metrics = evaluate_cameras(c2w, K, points, gt_c2w, scale @ gt_K, density, grid_lo, voxel)
metrics = {k: (v if isinstance(v, str) else float(v) if np.ndim(v) == 0 else np.asarray(v).tolist()) for k, v in metrics.items()}
metrics["backend"] = attrs["backend"]
log.info("%s", metrics)
provenance = make_provenance("evaluate_cameras", dict(snakemake.params.items()), dict(snakemake.input.items()))
with atomic_path(snakemake.output.metrics) as tmp:
    tmp.write_text(json.dumps({"metrics": metrics, "provenance": provenance}, indent=2, sort_keys=True))
