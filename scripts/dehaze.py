"""dehaze: atmospheric light, per-video DehazeFormer fine-tuning, clean background -> background.h5."""

from wildsmoke.clean.dehaze.fine_tuning import (
    DehazeConfig,
    atmospheric_light,
    blend_revealed,
    fine_tune,
    preview_rows,
    recover_background,
)
from wildsmoke.clean.dehaze.network import dehazeformer_t
from wildsmoke.config import stage_config
from wildsmoke.core.device import compute_device, device_name
from wildsmoke.core.preview import curve, strip
from wildsmoke.io.checkpoint import load_dehaze_weights, write_dehaze_model
from wildsmoke.io.h5 import read_depth_cameras, read_h5, write_h5
from wildsmoke.io.png import write_png
from wildsmoke.io.provenance import make_provenance
from wildsmoke.io.runlog import progress, start

log = start(snakemake.log[0], "dehaze", snakemake.output, snakemake.threads)

config = stage_config(DehazeConfig, snakemake.params.settings, "dehaze")
device = compute_device()  # the network is fine-tuned and run there
log.info("device: %s", device_name(device))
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
with progress(len(frames), "the network on the frames") as bar:
    network = recover_background(model, frames, masks, config, device, progress=bar.update, workers=snakemake.threads)
blended = None  # the network's background, or with a reveal its blend with what other frames show
if config.reveal_window > 0:
    geometry = read_depth_cameras(snakemake.input.cameras) if config.reveal_method == "depth" else None  # None: by flow
    with progress(len(frames), "revealing the background in other frames") as bar:
        blended = blend_revealed(frames, masks, network, config, geometry, progress=bar.update, workers=snakemake.threads)
    log.info("%s", blended.summary)
background = network if blended is None else blended.background

provenance = make_provenance("dehaze", dict(snakemake.params.items()), dict(snakemake.input.items()), device_name(device))
write_dehaze_model(snakemake.output.model, model, provenance, losses)
write_h5(snakemake.output.background, {"background": background}, provenance, attrs={"atmospheric_light": light})
write_png(snakemake.output.preview, strip(preview_rows(frames, network, blended)), provenance)
write_png(snakemake.output.curve, curve(losses), provenance)
