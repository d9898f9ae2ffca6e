"""visual: grey Gaussians fitted per frame and advected by the physical particles -> visual.h5, visual.png."""

import numpy as np

from wildsmoke.asset.evaluation import render_predictions
from wildsmoke.config import stage_config
from wildsmoke.core.preview import pick_frames, strip
from wildsmoke.io.h5 import read_attrs, read_h5, write_h5
from wildsmoke.io.png import write_png
from wildsmoke.io.provenance import make_provenance
from wildsmoke.io.runlog import progress, start
from wildsmoke.io.scene import read_supervision
from wildsmoke.particles.gaussians import Switches
from wildsmoke.particles.visual import VisualConfig, train_visual

log = start(snakemake.log[0], "visual", snakemake.output, snakemake.threads)
from wildsmoke.core.taichi_runtime import init  # noqa: E402  (after the log: taichi prints at start)

device = f"taichi {init(snakemake.threads)}, torch cpu"  # the taichi kernels run on CUDA when torch sees a GPU
log.info("device: %s", device)

config = stage_config(VisualConfig, dict(snakemake.params.settings), "visual")
switches = stage_config(Switches, dict(snakemake.params.switches), "ablation")
train, total = snakemake.params.train, snakemake.params.total
views = snakemake.input.get("views") if switches.multiview else None
supervision, fps = read_supervision(
    snakemake.input.smoke, snakemake.input.frames, snakemake.input.cameras, views, train, switches
)
(points,) = read_h5(snakemake.input.points, "points")
(physical,) = read_h5(snakemake.input.physical, "positions")
kernel_radius = float(read_attrs(snakemake.input.physical)["kernel_radius"])

with progress(total, "visual frames") as bar:
    result = train_visual(supervision, points, physical, kernel_radius, config, switches, total, on_frame=lambda t: bar.update(1))
log.info("%d Gaussians a frame, final loss %.4f", len(result.frames[0]["positions"]), float(result.losses[-1]))

stacked = {name: np.stack([f[name] for f in result.frames]) for name in result.frames[0]}
provenance = make_provenance("visual", dict(snakemake.params.items()), dict(snakemake.input.items()), device)
write_h5(
    snakemake.output.visual,
    {**stacked, "losses": result.losses, "frame_of_step": result.frame_of_step},
    provenance,
    attrs={"train_frames": train, "fps": fps},
)
c2w, K = read_h5(snakemake.input.cameras, "c2w", "K")
height, width = supervision.images.shape[-2:]
shown = pick_frames(train)  # render only the training frames the strip shows
renders = render_predictions([result.frames[t] for t in shown], c2w[shown], K[shown], width, height)["input_view"]
write_png(snakemake.output.preview, strip([supervision.images[shown], renders]), provenance)
