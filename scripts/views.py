"""views: SV4D-style novel views of every frame (built-in, or imported SV4D 2.0 clips) -> views.h5."""

from pathlib import Path

import numpy as np

from wildsmoke.config import stage_config
from wildsmoke.io.h5 import dataset_names, read_h5, split_rows, write_h5
from wildsmoke.io.png import write_png
from wildsmoke.io.provenance import make_provenance
from wildsmoke.io.runlog import set_threads, start
from wildsmoke.io.sv4d import sv4d_files
from wildsmoke.io.video import read_frames
from wildsmoke.views.lift import builtin
from wildsmoke.views.schedule import ViewsConfig, clips, frame_weights
from wildsmoke.views.scores import contact_sheet
from wildsmoke.views.sv4d import import_clips

log = start(snakemake.log[0], "views", snakemake.output)
set_threads(snakemake.threads)

settings = dict(snakemake.params.settings)
if "offsets" in settings:
    settings["offsets"] = tuple(float(v) for v in settings["offsets"])
config = stage_config(ViewsConfig, settings, "views")
smoke, alpha = read_h5(snakemake.input.smoke, "smoke", "alpha")
c2w, K = read_h5(snakemake.input.cameras, "c2w", "K")
(points,) = read_h5(snakemake.input.points, "points")
frame_points = None  # each frame's own surface points, where the cameras backend measured them
if "frame_points" in dataset_names(snakemake.input.points):
    surface, offsets = read_h5(snakemake.input.points, "frame_points", "frame_offsets")
    frame_points = split_rows(surface, offsets)
total, height, width = smoke.shape

if "imported" in snakemake.input.keys():
    files = sv4d_files(Path(snakemake.input.imported), clips(total, config.clip_length), config.offsets)  # all checked first

    def clip_videos(first, last):
        decoded = {offset: read_frames(path, last - first + 1)[0] for offset, path in zip(config.offsets, files[first])}
        return {offset: frames.astype(np.float32) / 255.0 for offset, frames in decoded.items()}

    views, backend = import_clips(smoke, alpha, c2w, points, config, clip_videos), "import"
else:
    views, backend = builtin(smoke, alpha, c2w, K, points, config, frame_points), "builtin"
images, opacity, cameras = views.images, views.alpha, views.c2w
weights = np.repeat(
    frame_weights(total, config.clip_length, config.decay, config.min_weight)[:, None], len(config.offsets), axis=1
)
log.info("%s views at %s deg: %d frames, mean opacity %.3f", backend, config.offsets, total, float(opacity.mean()))

provenance = make_provenance("views", dict(snakemake.params.items()), dict(snakemake.input.items()))
write_h5(
    snakemake.output.views,
    {
        "images": images,
        "alpha": opacity,
        "c2w": cameras,
        "azimuth_deg": np.asarray(config.offsets, np.float32),
        "weights": weights.astype(np.float32),
    },
    provenance,
    attrs={"backend": backend, "clip_length": config.clip_length, "elevation_deg": config.elevation_deg},
)
write_png(snakemake.output.preview, contact_sheet(images, smoke), provenance)
