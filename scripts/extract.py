"""extract: clean smoke -> results/{scene}/smoke.h5 (smoke, alpha: (T,H,W) in [0,1])."""

import numpy as np

from wildsmoke.clean.extract import dense_smoke, fit_smoke_grey, light_smoke, masked_smoke
from wildsmoke.clean.reveal import fill_unrevealed, reveal_hidden
from wildsmoke.core.imaging import SMOKE_MASK_LEVEL
from wildsmoke.core.preview import strip
from wildsmoke.io.h5 import read_attrs, read_depth_cameras, read_h5, write_h5
from wildsmoke.io.png import write_png
from wildsmoke.io.provenance import make_provenance
from wildsmoke.io.runlog import progress, set_threads, start

log = start(snakemake.log[0], "extract", snakemake.output)
set_threads(snakemake.threads)

(frames,) = read_h5(snakemake.input.frames, "frames")
(soft_masks,) = read_h5(snakemake.input.masks, "masks")
smoke_type = read_attrs(snakemake.input.masks)["smoke_type"]
attrs = {"smoke_type": smoke_type}
settings = snakemake.params.settings
if smoke_type == "light":
    (background,) = read_h5(snakemake.input.background, "background")
    atmospheric_light = read_attrs(snakemake.input.background)["atmospheric_light"]
    atmospheric_grey = float(np.mean(atmospheric_light))
    grey = atmospheric_grey
    if settings["smoke_grey"] == "fit":
        fitted = fit_smoke_grey(frames, background, soft_masks, settings["window_sigma_px"])
        if fitted is None:
            log.warning("the background is too uniform in colour to fit the smoke's grey: using the atmospheric light's")
        else:
            grey = fitted
    log.info("smoke grey %.3f (the atmospheric light's %.3f)", grey, atmospheric_grey)
    smoke, alpha = light_smoke(frames, background, grey, soft_masks, settings["colour_prior"], settings["window_sigma_px"])
    attrs["atmospheric_light"] = atmospheric_light
    attrs["smoke_grey"] = grey
else:
    grey = background = None
    if settings["smoke_grey"] == "fit":
        geometry = (
            read_depth_cameras(snakemake.input.cameras) if settings["dense_reveal_method"] == "depth" else None
        )  # None: by flow
        with progress(len(frames), "revealing the background behind the smoke") as bar:
            hidden = reveal_hidden(
                frames,
                soft_masks,
                settings["dense_clean_margin_px"],
                settings["dense_reveal_window"],
                geometry,
                progress=bar.update,
            )
        log.info("%s; push-pull fills the rest", hidden.summary())
        background = fill_unrevealed(hidden.revealed, hidden.clean | hidden.found)
        grey = fit_smoke_grey(frames, background, soft_masks, settings["window_sigma_px"])
    if grey is None:
        log.warning(
            "the background behind the smoke cannot separate its opacity from its radiance "
            "(uniform in colour, or smoke_grey is not 'fit'): the opacity is the mask"
        )
        smoke, alpha = masked_smoke(frames, soft_masks)
    else:
        log.info("smoke grey %.3f fitted", grey)
        smoke, alpha = dense_smoke(
            frames,
            soft_masks,
            background,
            grey,
            settings["colour_prior"],
            settings["window_sigma_px"],
            settings["dense_radiance"],
        )
        attrs["smoke_grey"] = grey
inside = soft_masks > SMOKE_MASK_LEVEL
log.info("%s smoke: mean opacity in the masks %.3f", smoke_type, alpha[inside].mean() if inside.any() else 0.0)

provenance = make_provenance("extract", dict(snakemake.params.items()), dict(snakemake.input.items()))
write_h5(
    snakemake.output.smoke,
    {"smoke": smoke, "alpha": alpha},
    provenance,
    attrs=attrs,
)
rows = [frames] + ([] if background is None else [background]) + [smoke, alpha]  # frames, background, smoke, opacity
write_png(snakemake.output.preview, strip(rows), provenance)
