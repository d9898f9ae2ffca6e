"""cameras: per-frame cameras and initial smoke points -> cameras.h5, points.h5, cameras.png."""

import json
from pathlib import Path

import numpy as np

from wildsmoke.cameras.dust3r import from_dust3r
from wildsmoke.cameras.evaluation import plot_cameras
from wildsmoke.cameras.model import CameraConfig
from wildsmoke.cameras.sfm import builtin
from wildsmoke.cameras.transforms import from_transforms
from wildsmoke.config import stage_config
from wildsmoke.io.dust3r import read_dust3r
from wildsmoke.io.h5 import read_attrs, read_h5, row_offsets, write_h5
from wildsmoke.io.png import write_png
from wildsmoke.io.provenance import make_provenance
from wildsmoke.io.runlog import set_threads, start
from wildsmoke.io.transforms import read_transforms

log = start(snakemake.log[0], "cameras", snakemake.output)
set_threads(snakemake.threads)

settings = dict(snakemake.params.settings)
backend = snakemake.params.backend
config = stage_config(CameraConfig, {k: v for k, v in settings.items() if k != "backend"}, "cameras")
(frames,) = read_h5(snakemake.input.frames, "frames")
(masks,) = read_h5(snakemake.input.masks, "masks")
height, width = frames.shape[1:3]
attrs = read_attrs(snakemake.input.frames)

if backend == "dust3r":
    path = snakemake.input.dust3r
    arrays = read_dust3r(path, len(frames))
    try:
        cameras = from_dust3r(**arrays, masks=masks, working_size=(width, height), config=config)
    except ValueError as error:
        raise ValueError(f"{path}: {error}") from None
elif backend == "transforms":
    source_hw = (int(attrs["source_height"]), int(attrs["source_width"]))
    view = read_transforms(snakemake.input.transforms, Path(snakemake.params.video).name, len(frames), source_hw)
    source_height, source_width = view.camera_hw or source_hw
    cameras = from_transforms(
        view.transform_matrix, view.camera_angle_x, (source_width, source_height), (width, height), masks, config
    )
else:
    cameras = builtin(frames, masks, config)
for note in cameras.notes:
    log.warning("%s", note)
log.info("%s cameras: %d frames, %d points", cameras.backend, len(cameras.c2w), len(cameras.points))

provenance = make_provenance("cameras", dict(snakemake.params.items()), dict(snakemake.input.items()))
camera_arrays = {
    "c2w": cameras.c2w.astype(np.float64),
    "K": cameras.K.astype(np.float64),
    "source_to_world": cameras.source_to_world,
}
if cameras.depth is not None:
    camera_arrays["depth"] = cameras.depth
    log.info("per-pixel depth measured at %.1f%% of the pixels", 100.0 * float(np.isfinite(cameras.depth).mean()))
write_h5(
    snakemake.output.cameras,
    camera_arrays,
    provenance,
    attrs={
        "width": width,
        "height": height,
        "backend": cameras.backend,
        "notes": json.dumps(cameras.notes),
        "world_unit": "mean distance from the camera centres to the smoke points' centroid",
    },
)
point_arrays = {"points": cameras.points.astype(np.float32)}
if cameras.frame_points is not None:
    counts = [len(p) for p in cameras.frame_points]
    point_arrays["frame_points"] = np.concatenate(cameras.frame_points).astype(np.float32).reshape(-1, 3)
    point_arrays["frame_offsets"] = row_offsets(counts)
    log.info("per-frame surface points: %d to %d a frame", min(counts), max(counts))
write_h5(snakemake.output.points, point_arrays, provenance)
write_png(snakemake.output.preview, plot_cameras(cameras.c2w, cameras.points), provenance)
