"""masks: one-shot propagation (or import) -> results/{scene}/masks.h5 (masks (T,H,W) f_g-smoothed)."""

import contextlib

import numpy as np

from wildsmoke.cameras.dust3r import from_dust3r
from wildsmoke.clean.annotate import fit_reference_mask
from wildsmoke.clean.masks.complete import classify_smoke_type, masks_from_reference, smoke_visibility
from wildsmoke.clean.masks.propagate import MaskConfig, smooth_boundary
from wildsmoke.config import stage_config
from wildsmoke.core.preview import overlay, strip
from wildsmoke.io.dust3r import read_dust3r
from wildsmoke.io.h5 import read_attrs, read_h5, write_h5
from wildsmoke.io.png import read_mask_folder, read_mask_png, write_png
from wildsmoke.io.provenance import make_provenance
from wildsmoke.io.runlog import progress, set_threads, start

log = start(snakemake.log[0], "masks", snakemake.output)
set_threads(snakemake.threads)

config = stage_config(MaskConfig, snakemake.params.settings, "masks")
(frames,) = read_h5(snakemake.input.frames, "frames")
attrs = read_attrs(snakemake.input.frames)
source_size = (attrs["source_height"], attrs["source_width"])
working = frames.shape[1:3]
reference = read_mask_png(snakemake.input.reference)
index = snakemake.params.reference_frame  # the frame the reference annotates (config.check_prompts: inside the clip)
# read and check dust3r.npz before the slow propagation: a broken file stops here, in seconds
dust3r = None
if "dust3r" in snakemake.input.keys() and "imported" not in snakemake.input.keys():
    dust3r = read_dust3r(snakemake.input.dust3r, len(frames))

if "imported" in snakemake.input.keys():
    backend = "import"
    folder = snakemake.input.imported
    imported = read_mask_folder(folder, len(frames), sizes=(tuple(source_size), tuple(working)))
    masks = np.stack(
        [  # imported masks may cover the whole frame (smoke filling the view)
            fit_reference_mask(m, source_size, working, f"{folder} (mask {t})", max_fraction=None)
            if m.any()
            else np.zeros(working, bool)
            for t, m in enumerate(imported)
        ]
    )
    log.info("imported %d masks from %s", len(masks), folder)
else:
    backend = "builtin"
    cameras_for = None
    if dust3r is not None:

        def cameras_for(masks):
            try:
                return from_dust3r(
                    **dust3r,
                    masks=smooth_boundary(masks, config.smoothing_sigma),
                    working_size=(working[1], working[0]),
                    conf_threshold=snakemake.params.conf_threshold,
                )
            except ValueError as error:
                raise ValueError(f"{snakemake.input.dust3r}: {error}") from None

    @contextlib.contextmanager
    def bar(description):
        with progress(len(frames), description) as shown:
            yield shown.update

    masks, lines = masks_from_reference(frames, reference, index, config, cameras_for, bar)
    for line in lines:
        log.info("%s", line)

soft = smooth_boundary(masks, config.smoothing_sigma)
visibility = smoke_visibility(frames, masks)
declared = snakemake.params.smoke
smoke_type = classify_smoke_type(frames, masks, config) if declared == "auto" else declared
log.info(
    "backend %s; smoke visibility %.3f; smoke type %s (%s)",
    backend,
    visibility,
    smoke_type,
    "decided" if declared == "auto" else "declared",
)

provenance = make_provenance("masks", dict(snakemake.params.items()), dict(snakemake.input.items()))
write_h5(
    snakemake.output.masks,
    {"masks": soft},
    provenance,
    attrs={
        "smoke_type": smoke_type,
        "smoke_type_source": "auto" if declared == "auto" else "scene",
        "background_visibility": visibility,
        "backend": backend,
    },
)
write_png(snakemake.output.preview, strip([overlay(frames, soft)]), provenance)
