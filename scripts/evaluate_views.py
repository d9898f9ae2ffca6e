"""evaluate_views: novel views against the GT density rendered at the same cameras -> view_metrics.json.

The estimated world is mapped to the ground truth's by one similarity (Umeyama on the camera
centres); each view camera is mapped through it, the GT density of its frame is rendered
there (shading fitted on the input view), and views and the baseline (the extracted input
frame reused unchanged) are scored per offset.
"""

import json

import numpy as np

from wildsmoke.core.geometry import umeyama
from wildsmoke.io.atomic import atomic_path
from wildsmoke.io.gt import read_gt
from wildsmoke.io.h5 import read_attrs, read_h5
from wildsmoke.io.provenance import make_provenance
from wildsmoke.io.runlog import progress, set_threads, start
from wildsmoke.render.volume import fit_shading, render_density
from wildsmoke.views.scores import view_scores

log = start(snakemake.log[0], "evaluate_views", snakemake.output)
set_threads(snakemake.threads)

images, alpha, view_c2w, offsets = read_h5(snakemake.input.views, "images", "alpha", "c2w", "azimuth_deg")
c2w, K = read_h5(snakemake.input.cameras, "c2w", "K")
smoke, smoke_alpha = read_h5(snakemake.input.smoke, "smoke", "alpha")
attrs = read_attrs(snakemake.input.cameras)
total, count, height, width = images.shape
frames = np.arange(0, total, snakemake.params.frame_stride)
gt = read_gt(
    snakemake.input.gt,
    ("c2w", "density", "grid_lo", "voxel", "sigma_scale", "video", "K", "smoke_input"),
    total,
    "the view evaluation",
)
gt_c2w, density = gt["c2w"], gt["density"].astype(np.float32)
grid_lo, voxel, sigma_scale = gt["grid_lo"], float(gt["voxel"]), float(gt["sigma_scale"])
gt_height, gt_width = gt["video"].shape[1:3]
gt_K = np.diag([width / gt_width, height / gt_height, 1.0]) @ gt["K"].astype(np.float64)
gt_smoke = gt["smoke_input"].astype(np.float32)

scale, rotation, translation = umeyama(c2w[:, :3, 3], gt_c2w[:, :3, 3])


def to_gt(pose):
    """A camera of the estimated world in the GT world (rotation and centre; scale moves only the centre)."""
    mapped = np.eye(4)
    mapped[:3, :3] = rotation @ pose[:3, :3]
    mapped[:3, 3] = scale * rotation @ pose[:3, 3] + translation
    return mapped


key, key_alpha = zip(
    *[
        render_density(density[t], grid_lo, voxel, sigma_scale, gt_c2w[t], gt_K, height, width, light=1.0, ambient=0.0)
        for t in frames
    ]
)
light, ambient = fit_shading(np.stack(key), np.stack(key_alpha), gt_smoke[frames])
log.info("GT shading: light %.3f, ambient %.3f; alignment scale %.4g", light, ambient, scale)

truth = np.zeros((len(frames), count, height, width), np.float32)
truth_alpha = np.zeros_like(truth)
with progress(len(frames) * count, "rendering GT views") as bar:
    for i, t in enumerate(frames):
        for v in range(count):
            truth[i, v], truth_alpha[i, v] = render_density(
                density[t], grid_lo, voxel, sigma_scale, to_gt(view_c2w[t, v]), gt_K, height, width, light=light, ambient=ambient
            )
            bar.update(1)
offsets = tuple(float(o) for o in offsets)
reused = np.repeat(smoke[frames][:, None], count, axis=1)
reused_alpha = np.repeat(smoke_alpha[frames][:, None], count, axis=1)
metrics = {
    "views": view_scores(images[frames], alpha[frames], truth, truth_alpha, offsets),
    "input_frame_reused": view_scores(reused, reused_alpha, truth, truth_alpha, offsets),
    "frames_scored": frames.tolist(),
    "views_backend": read_attrs(snakemake.input.views)["backend"],
    "cameras_backend": attrs["backend"],
}
log.info("%s", json.dumps(metrics))
provenance = make_provenance("evaluate_views", dict(snakemake.params.items()), dict(snakemake.input.items()))
with atomic_path(snakemake.output.metrics) as tmp:
    tmp.write_text(json.dumps({"metrics": metrics, "provenance": provenance}, indent=2, sort_keys=True))
