"""dehaze: atmospheric light, per-video DehazeFormer fine-tuning, clean background -> background.h5."""

import torch

from wildsmoke.clean.dehaze.fine_tuning import (
    DehazeConfig,
    atmospheric_light,
    blend_revealed,
    fine_tune,
    recover_background,
)
from wildsmoke.clean.dehaze.network import dehazeformer_t
from wildsmoke.config import stage_config
from wildsmoke.core.preview import curve, overlay, strip
from wildsmoke.io.atomic import atomic_path
from wildsmoke.io.checkpoint import load_dehaze_weights
from wildsmoke.io.h5 import read_depth_cameras, read_h5, write_h5
from wildsmoke.io.png import write_png
from wildsmoke.io.provenance import make_provenance
from wildsmoke.io.runlog import progress, set_threads, start

log = start(snakemake.log[0], "dehaze", snakemake.output)
set_threads(snakemake.threads)

config = stage_config(DehazeConfig, snakemake.params.settings, "dehaze")
device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
model = dehazeformer_t().to(device)
if "weights" in snakemake.input.keys():  # checked and loaded before the frames are read
    load_dehaze_weights(model, snakemake.input.weights)
    log.info("starting from official weights %s", snakemake.input.weights)
(frames,) = read_h5(snakemake.input.frames, "frames")
(masks,) = read_h5(snakemake.input.masks, "masks")

light = atmospheric_light(frames, masks, config)
log.info("atmospheric light A = %s", light.round(4).tolist())
with progress(config.iterations, "fine-tuning DehazeFormer-T") as bar:
    losses = fine_tune(model, frames, masks, light, config, device, progress=bar.update)
background = recover_background(model, frames, masks, config, device)
rows = [frames, background]
if config.reveal_window > 0:
    geometry = read_depth_cameras(snakemake.input.cameras) if config.reveal_method == "depth" else None  # None: by flow
    with progress(len(frames), "revealing the background in other frames") as bar:
        blended = blend_revealed(frames, masks, background, config, geometry, progress=bar.update)
    log.info("%s", blended.summary)
    background = blended.background
    rows += [overlay(blended.revealed, blended.found), background]

provenance = make_provenance("dehaze", dict(snakemake.params.items()), dict(snakemake.input.items()))
with atomic_path(snakemake.output.model) as tmp:
    torch.save({"state_dict": model.state_dict(), "provenance": provenance, "losses": losses}, tmp)
write_h5(
    snakemake.output.background,
    {"background": background},
    provenance,
    attrs={"atmospheric_light": light},
)
write_png(snakemake.output.preview, strip(rows), provenance)  # frames, network, [revealed (tinted where found), blend]
write_png(snakemake.output.curve, curve(losses), provenance)
