"""asset: visual + physical particles, cameras and grids -> asset.h5 (docs/asset.md), asset.png."""

from wildsmoke.asset.grids import AssetConfig, asset_grids, density_projections, world_buoyancy
from wildsmoke.config import stage_config
from wildsmoke.core.preview import strip
from wildsmoke.io.asset import validate_asset, write_asset
from wildsmoke.io.h5 import read_attrs, read_h5
from wildsmoke.io.png import write_png
from wildsmoke.io.provenance import make_provenance
from wildsmoke.io.runlog import progress, start

DISPLAY_FLOOR = 1e-6  # projections are shown divided by their maximum, floored here

log = start(snakemake.log[0], "asset", snakemake.output, snakemake.threads)

fields = ("positions", "colors", "scales", "opacities", "rotations")
visual = dict(zip(fields, read_h5(snakemake.input.visual, *fields)))
positions, velocities = read_h5(snakemake.input.physical, "positions", "velocities")
pbf = read_attrs(snakemake.input.physical)
c2w, K = read_h5(snakemake.input.cameras, "c2w", "K")
camera_attrs = read_attrs(snakemake.input.cameras)
train, total = snakemake.params.train, snakemake.params.total
frames = [{k: visual[k][t] for k in fields} for t in range(total)]
fps = float(pbf["fps"])
buoyancy = world_buoyancy(float(pbf["buoyancy"]), float(pbf["world_scale"]), float(pbf["pbf_dt"]), fps)
with progress(total, "grids") as bar:
    resolution = stage_config(AssetConfig, snakemake.params.settings, "asset").grid_resolution
    density, velocity, origin, voxel = asset_grids(
        frames, positions, velocities, pbf["render_scale"], resolution, bar.update, workers=snakemake.threads
    )
log.info("grid %s cells of %.4g world units from %s", density.shape[1:], voxel, origin.tolist())

provenance = make_provenance("asset", dict(snakemake.params.items()), dict(snakemake.input.items()))
cameras = {"c2w": c2w[:total], "K": K[:total], "width": int(camera_attrs["width"]), "height": int(camera_attrs["height"])}
units = (
    "world units / s^2, the learned upward acceleration of the smoke (PBF's, over its world "
    f"scale {float(pbf['world_scale']):.6g} PBF units per world unit, times "
    f"(PBF dt x fps)^2 = ({float(pbf['pbf_dt']):.4g} x {fps:.4g})^2: PBF steps one video frame per PBF dt)"
)
write_asset(
    snakemake.output.asset, {**cameras, "fps": fps}, frames,
    [{"positions": positions[t], "velocities": velocities[t]} for t in range(total)],
    {"density": density, "velocity": velocity, "origin": origin, "voxel_size": voxel},
    {"train_frames": train, "future_frames": total - train, "buoyancy": buoyancy, "buoyancy_units": units, "up_axis": "y"},
    provenance,
)  # fmt: skip
problems = validate_asset(snakemake.output.asset)
if problems:
    raise RuntimeError(f"{snakemake.output.asset}: the asset written fails its own check: {problems}")
shown = [view / max(float(view.max()), DISPLAY_FLOOR) for view in density_projections(density)]
write_png(snakemake.output.preview, strip(shown), provenance)
