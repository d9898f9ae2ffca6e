"""geometry: DUSt3R's cameras, per-pixel depth and pointmaps, read and checked once -> results/{scene}/geometry.h5."""

import numpy as np

from wildsmoke.cameras.pointmaps import GeometryConfig, dust3r_geometry
from wildsmoke.config import stage_config
from wildsmoke.io.dust3r import read_dust3r
from wildsmoke.io.geometry import write_geometry
from wildsmoke.io.h5 import read_h5
from wildsmoke.io.provenance import make_provenance
from wildsmoke.io.runlog import start

log = start(snakemake.log[0], "geometry", snakemake.output, snakemake.threads)

config = stage_config(GeometryConfig, snakemake.params.settings, "geometry")
(frames,) = read_h5(snakemake.input.frames, "frames")
height, width = frames.shape[1:3]
path = snakemake.input.dust3r
arrays = read_dust3r(path, len(frames))
try:
    geometry = dust3r_geometry(**arrays, working_size=(width, height), config=config)
except ValueError as error:
    raise ValueError(f"{path}: {error}") from None
for note in geometry.notes:
    log.warning("%s", note)
log.info(
    "%d cameras at %dx%d px; depth measured at %.1f%% of the pixels (conf > %g)",
    len(geometry.c2w),
    width,
    height,
    100.0 * float(np.isfinite(geometry.depth).mean()),
    geometry.conf_threshold,
)

provenance = make_provenance("geometry", dict(snakemake.params.items()), dict(snakemake.input.items()))
write_geometry(snakemake.output.geometry, geometry, provenance)
