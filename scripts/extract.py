"""extract: clean smoke -> results/{scene}/smoke.h5 (smoke, alpha: (T,H,W) in [0,1])."""

from wildsmoke.clean.extract import ExtractConfig, extract_dense, extract_light
from wildsmoke.config import stage_config
from wildsmoke.core.imaging import SMOKE_MASK_LEVEL
from wildsmoke.core.preview import strip
from wildsmoke.io.h5 import read_attrs, read_depth_cameras, read_h5, write_h5
from wildsmoke.io.png import write_png
from wildsmoke.io.provenance import make_provenance
from wildsmoke.io.runlog import progress, start

log = start(snakemake.log[0], "extract", snakemake.output, snakemake.threads)
config = stage_config(ExtractConfig, snakemake.params.settings, "extract")

(frames,) = read_h5(snakemake.input.frames, "frames")
(soft_masks,) = read_h5(snakemake.input.masks, "masks")
smoke_type = read_attrs(snakemake.input.masks)["smoke_type"]
attrs = {"smoke_type": smoke_type}
if smoke_type == "light":
    (background,) = read_h5(snakemake.input.background, "background")
    attrs["atmospheric_light"] = read_attrs(snakemake.input.background)["atmospheric_light"]
    extraction = extract_light(frames, soft_masks, background, attrs["atmospheric_light"], config)
else:
    by_depth = config.smoke_grey == "fit" and config.dense_reveal_method == "depth"
    geometry = read_depth_cameras(snakemake.input.cameras) if by_depth else None  # None: by flow
    with progress(len(frames), "revealing the background behind the smoke") as bar:
        extraction = extract_dense(frames, soft_masks, config, geometry, progress=bar.update, workers=snakemake.threads)
for note in extraction.notes:
    log.info("%s", note)
if extraction.smoke_grey is not None:
    attrs["smoke_grey"] = extraction.smoke_grey
inside = soft_masks > SMOKE_MASK_LEVEL
mean_opacity = extraction.alpha[inside].mean() if inside.any() else 0.0
log.info("%s smoke: mean opacity in the masks %.3f", smoke_type, mean_opacity)

provenance = make_provenance("extract", dict(snakemake.params.items()), dict(snakemake.input.items()))
write_h5(snakemake.output.smoke, {"smoke": extraction.smoke, "alpha": extraction.alpha}, provenance, attrs=attrs)
shown = [] if extraction.background is None else [extraction.background]
write_png(snakemake.output.preview, strip([frames, *shown, extraction.smoke, extraction.alpha]), provenance)
