"""asset: visual + physical particles, cameras and grids -> asset.h5 (docs/asset.md), asset.png."""

import numpy as np

from wildsmoke.asset.grids import density_grid, grid_bounds, velocity_grid
from wildsmoke.core.preview import strip
from wildsmoke.io.asset import validate_asset, write_asset
from wildsmoke.io.h5 import read_attrs, read_h5
from wildsmoke.io.png import write_png
from wildsmoke.io.provenance import make_provenance
from wildsmoke.io.runlog import progress, set_threads, start

DISPLAY_FLOOR = 1e-6  # projections are shown divided by their maximum, floored here

log = start(snakemake.log[0], "asset", snakemake.output)
set_threads(snakemake.threads)

fields = ("positions", "colors", "scales", "opacities", "rotations")
visual = dict(zip(fields, read_h5(snakemake.input.visual, *fields)))
physical_positions, physical_velocities = read_h5(snakemake.input.physical, "positions", "velocities")
physical_attrs = read_attrs(snakemake.input.physical)
c2w, K = read_h5(snakemake.input.cameras, "c2w", "K")
camera_attrs = read_attrs(snakemake.input.cameras)
train, total = snakemake.params.train, snakemake.params.total
frames = [{k: visual[k][t] for k in fields} for t in range(total)]

fps = float(physical_attrs["fps"])
# PBF steps one video frame in pbf_dt of its own seconds: its acceleration in real seconds scales by (pbf_dt fps)^2.
buoyancy = float(physical_attrs["buoyancy"]) / float(physical_attrs["world_scale"]) * (float(physical_attrs["pbf_dt"]) * fps) ** 2
origin, voxel, shape = grid_bounds(frames, snakemake.params.settings["grid_resolution"])
log.info("grid %s cells of %.4g world units from %s", shape, voxel, origin.tolist())
density = np.zeros((total, *shape), np.float32)
velocity = np.zeros((total, *shape, 3), np.float32)
with progress(total, "grids") as bar:
    for t in range(total):
        density[t] = density_grid(frames[t], origin, voxel, shape)
        velocity[t] = velocity_grid(
            physical_positions[t], physical_velocities[t], physical_attrs["render_scale"], origin, voxel, shape
        )
        bar.update(1)

provenance = make_provenance("asset", dict(snakemake.params.items()), dict(snakemake.input.items()))
write_asset(
    snakemake.output.asset,
    cameras={
        "c2w": c2w[:total],
        "K": K[:total],
        "width": int(camera_attrs["width"]),
        "height": int(camera_attrs["height"]),
        "fps": fps,
    },
    visual=frames,
    physical=[{"positions": physical_positions[t], "velocities": physical_velocities[t]} for t in range(total)],
    grid={"density": density, "velocity": velocity, "origin": origin, "voxel_size": voxel},
    attrs={
        "train_frames": train,
        "future_frames": total - train,
        "buoyancy": buoyancy,
        "buoyancy_units": "world units / s^2, the learned upward acceleration of the smoke (PBF's, over its world "
        f"scale {float(physical_attrs['world_scale']):.6g} PBF units per world unit, times "
        f"(PBF dt x fps)^2 = ({float(physical_attrs['pbf_dt']):.4g} x {fps:.4g})^2: PBF steps "
        "one video frame per PBF dt)",
        "up_axis": "y",
    },
    provenance=provenance,
)
problems = validate_asset(snakemake.output.asset)
if problems:
    raise RuntimeError(f"{snakemake.output.asset}: the asset written fails its own check: {problems}")
front = density.sum(axis=3).transpose(0, 2, 1)[:, ::-1]  # (T, Y, X), y up
top = density.sum(axis=2).transpose(0, 2, 1)  # (T, Z, X)
write_png(
    snakemake.output.preview,
    strip([front / max(float(front.max()), DISPLAY_FLOOR), top / max(float(top.max()), DISPLAY_FLOOR)]),
    provenance,
)
