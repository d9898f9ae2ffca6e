"""views: SV4D-style novel views of every frame (the view prior on the built-in views, the built-in alone, or
imported SV4D 2.0 clips) -> views.h5."""

import json

from wildsmoke.config import stage_config
from wildsmoke.io.h5 import read_h5, read_points, write_h5
from wildsmoke.io.png import write_png
from wildsmoke.io.provenance import make_provenance
from wildsmoke.io.runlog import progress, set_threads, start
from wildsmoke.io.sv4d import sv4d_clips
from wildsmoke.views.lift import builtin
from wildsmoke.views.schedule import ViewsConfig, clips, views_file
from wildsmoke.views.scores import contact_sheet
from wildsmoke.views.sv4d import import_clips

log = start(snakemake.log[0], "views", snakemake.output, snakemake.threads)

config = stage_config(ViewsConfig, snakemake.params.settings, "views")
smoke, alpha = read_h5(snakemake.input.smoke, "smoke", "alpha")
c2w, K = read_h5(snakemake.input.cameras, "c2w", "K")
points, frame_points = read_points(snakemake.input.points)  # frame_points: each frame's own, where the backend measured them
total = len(smoke)

if "imported" in snakemake.input.keys():
    clip_videos = sv4d_clips(snakemake.input.imported, clips(total, config.clip_length), config.offsets)  # all checked first
    views, backend = import_clips(smoke, alpha, c2w, points, config, clip_videos), "import"
else:
    views, backend = builtin(smoke, alpha, c2w, K, points, config, frame_points), "builtin"
    if "prior" in snakemake.input.keys():  # torch (1.3-1.7 s to import) only for the learned prior
        from wildsmoke.core.device import compute_device
        from wildsmoke.views.prior_model import load_prior, prior_views

        set_threads(snakemake.threads)  # torch is loaded now: its threads and deterministic algorithms

        model, prior_provenance = load_prior(snakemake.input.prior)
        log.info("view prior %s: %s", snakemake.input.prior, json.dumps(prior_provenance.get("summary", {})))
        with progress(total, "view prior") as bar:
            views, backend = prior_views(model, views, smoke, alpha, c2w, K, compute_device(), bar.update), "prior"
log.info("%s views at %s deg: %d frames, mean opacity %.3f", backend, config.offsets, total, float(views.alpha.mean()))

provenance = make_provenance("views", dict(snakemake.params.items()), dict(snakemake.input.items()))
datasets, attrs = views_file(views, config, backend)
write_h5(snakemake.output.views, datasets, provenance, attrs=attrs)
write_png(snakemake.output.preview, contact_sheet(views.images, smoke), provenance)
