"""annotate: the reference mask of the reference frame -> results/{scene}/reference_mask.png (255 = smoke)."""

import numpy as np

from wildsmoke.clean.annotate import AnnotateConfig, fit_reference_mask, grabcut_mask, working_box
from wildsmoke.config import stage_config
from wildsmoke.core.preview import overlay
from wildsmoke.io.h5 import read_attrs, read_h5
from wildsmoke.io.png import read_mask_png, write_png
from wildsmoke.io.provenance import make_provenance
from wildsmoke.io.runlog import start

log = start(snakemake.log[0], "annotate", snakemake.output, snakemake.threads)

(frames,) = read_h5(snakemake.input.frames, "frames")
attrs = read_attrs(snakemake.input.frames)
source_size = (attrs["source_height"], attrs["source_width"])
working = frames.shape[1:3]
index = snakemake.params.reference_frame
if index >= len(frames):  # config.check_prompts checks it against frames.total; this guards a run by hand
    raise ValueError(
        f"config: scenes.{snakemake.wildcards.scene}.reference_frame = {index}: {snakemake.input.frames} "
        f"holds frames 0..{len(frames) - 1}; expected 0 <= reference_frame <= {len(frames) - 1}"
    )
inputs = {"frames": snakemake.input.frames}
if "mask" in snakemake.input.keys():
    inputs["mask"] = snakemake.input.mask
    mask = fit_reference_mask(read_mask_png(snakemake.input.mask), source_size, working, snakemake.input.mask)
    log.info("reference mask %s: %d smoke pixels", snakemake.input.mask, mask.sum())
else:
    # checked in the user's numbers (source pixels) before scaling, so that an error quotes them
    key = f"config: scenes.{snakemake.wildcards.scene}.box"
    box, note = working_box(snakemake.params.box, source_size, working, key)
    if note:
        log.warning("%s", note)
    mask = grabcut_mask(
        frames[index],
        box,
        stage_config(AnnotateConfig, snakemake.params.settings, "annotate").grabcut_iterations,
        f"{key} = {snakemake.params.box}",
    )
    log.info("GrabCut from box %s: %d smoke pixels", snakemake.params.box, mask.sum())

provenance = make_provenance("annotate", dict(snakemake.params.items()), inputs)
write_png(snakemake.output.mask, mask.astype(np.uint8) * 255, provenance)
write_png(snakemake.output.preview, overlay(frames[index : index + 1], mask[None].astype(np.float32))[0], provenance)
