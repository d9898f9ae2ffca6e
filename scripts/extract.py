"""extract: clean smoke -> results/{scene}/smoke.h5 (smoke, alpha: (T,H,W) in [0,1])."""

import numpy as np

from wildsmoke.extract import dense_smoke, fit_smoke_grey, light_smoke
from wildsmoke.imaging import SMOKE_MASK_LEVEL
from wildsmoke.io.h5 import read_attrs, read_h5, write_h5
from wildsmoke.io.png import write_png
from wildsmoke.io.provenance import make_provenance
from wildsmoke.io.runlog import set_threads, start
from wildsmoke.preview import strip

log = start(snakemake.log[0], "extract")
set_threads(snakemake.threads)

(frames,) = read_h5(snakemake.input.frames, "frames")
(soft_masks,) = read_h5(snakemake.input.masks, "masks")
smoke_type = read_attrs(snakemake.input.masks)["smoke_type"]
attrs = {"smoke_type": smoke_type}
if smoke_type == "light":
    (background,) = read_h5(snakemake.input.background, "background")
    atmospheric_light = read_attrs(snakemake.input.background)["atmospheric_light"]
    settings = snakemake.params.settings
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
    smoke, alpha = dense_smoke(frames, soft_masks)
inside = soft_masks > SMOKE_MASK_LEVEL
log.info("%s smoke: mean opacity in the masks %.3f", smoke_type, alpha[inside].mean() if inside.any() else 0.0)

provenance = make_provenance("extract", dict(snakemake.params.items()), dict(snakemake.input.items()))
write_h5(
    snakemake.output.smoke,
    {"smoke": smoke, "alpha": alpha},
    provenance,
    attrs=attrs,
    dataset_attrs={
        "smoke": {"units": "premultiplied grey radiance on black, [0, 1]", "shape": "(T, H, W)"},
        "alpha": {"units": "opacity, [0, 1]", "shape": "(T, H, W)"},
    },
)
write_png(snakemake.output.preview, strip([frames, smoke, alpha]), provenance)
