"""cameras: per-frame cameras and initial smoke points -> cameras.h5, points.h5, cameras.png."""

import numpy as np

from wildsmoke.cameras.backends import stage_cameras
from wildsmoke.cameras.evaluation import plot_cameras
from wildsmoke.cameras.model import CameraConfig
from wildsmoke.config import stage_config
from wildsmoke.io.cameras import write_cameras
from wildsmoke.io.geometry import read_geometry
from wildsmoke.io.h5 import read_attrs, read_h5
from wildsmoke.io.png import write_png
from wildsmoke.io.provenance import make_provenance
from wildsmoke.io.runlog import start
from wildsmoke.io.transforms import read_transforms

log = start(snakemake.log[0], "cameras", snakemake.output, snakemake.threads)

backend = snakemake.params.backend
config = stage_config(CameraConfig, snakemake.params.settings, "cameras")
(frames,) = read_h5(snakemake.input.frames, "frames")
(masks,) = read_h5(snakemake.input.masks, "masks")
inputs = dict(snakemake.input.items())
geometry = read_geometry(inputs["geometry"]) if backend == "dust3r" else None
transforms = None
if backend == "transforms":
    attrs = read_attrs(snakemake.input.frames)
    source_hw = (int(attrs["source_height"]), int(attrs["source_width"]))
    view = read_transforms(inputs["transforms"], snakemake.params.video_name, len(frames), source_hw)
    source_height, source_width = view.camera_hw or source_hw
    transforms = (view.transform_matrix, view.camera_angle_x, (source_width, source_height))

cameras = stage_cameras(backend, frames, masks, config, geometry=geometry, transforms=transforms, threads=snakemake.threads)
for note in cameras.notes:
    log.warning("%s", note)
log.info("%s cameras: %d frames, %d points", cameras.backend, len(cameras.c2w), len(cameras.points))
if cameras.depth is not None:
    log.info("per-pixel depth measured at %.1f%% of the pixels", 100.0 * float(np.isfinite(cameras.depth).mean()))
if cameras.frame_points is not None:
    counts = [len(p) for p in cameras.frame_points]
    log.info("per-frame surface points: %d to %d a frame", min(counts), max(counts))

provenance = make_provenance("cameras", dict(snakemake.params.items()), inputs)
write_cameras(snakemake.output.cameras, snakemake.output.points, cameras, provenance)
write_png(snakemake.output.preview, plot_cameras(cameras.c2w, cameras.points), provenance)
