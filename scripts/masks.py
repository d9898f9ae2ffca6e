"""masks: one-shot propagation (or import) -> results/{scene}/masks.h5 (masks (T,H,W) f_g-smoothed)."""

from wildsmoke.clean.masks.propagate import MaskConfig
from wildsmoke.clean.masks.stage import stage_masks
from wildsmoke.config import stage_config
from wildsmoke.core.preview import overlay, pick_frames, strip
from wildsmoke.io.geometry import read_geometry_depth
from wildsmoke.io.h5 import read_attrs, read_h5, write_h5
from wildsmoke.io.png import read_mask_folder, read_mask_png, write_png
from wildsmoke.io.provenance import make_provenance
from wildsmoke.io.runlog import progress_bars, start

log = start(snakemake.log[0], "masks", snakemake.output, snakemake.threads)

config = stage_config(MaskConfig, snakemake.params.settings, "masks")
(frames,) = read_h5(snakemake.input.frames, "frames")
attrs = read_attrs(snakemake.input.frames)
source_size = (attrs["source_height"], attrs["source_width"])
reference = read_mask_png(snakemake.input.reference)
inputs = dict(snakemake.input.items())
folder = inputs.get("imported")
imported = read_mask_folder(folder, len(frames), sizes=(source_size, frames.shape[1:3])) if folder else None
geometry = read_geometry_depth(inputs["geometry"]) if "geometry" in inputs else None

result = stage_masks(
    frames,
    reference,
    snakemake.params.reference_frame,  # the frame the reference annotates (config.check_prompts: inside the clip)
    config,
    snakemake.params.smoke,
    imported=imported,
    source_size=source_size,
    imported_from=folder or "",
    geometry=geometry,
    progress=progress_bars(len(frames)),
    workers=snakemake.threads,
)
for line in result.lines:
    log.info("%s", line)

provenance = make_provenance("masks", dict(snakemake.params.items()), inputs)
attrs = {
    "smoke_type": result.smoke_type,
    "smoke_type_source": result.smoke_type_source,
    "background_visibility": result.visibility,
    "backend": result.backend,
}
write_h5(snakemake.output.masks, {"masks": result.masks}, provenance, attrs=attrs)
shown = pick_frames(len(frames))  # the preview's frames, picked before the overlay: it never copies the clip
write_png(snakemake.output.preview, strip([overlay(frames[shown], result.masks[shown])]), provenance)
