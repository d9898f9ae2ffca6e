"""evaluate: render the asset along the input path and from frame 0's camera -> predictions.h5, metrics.json, MP4s.

With ground truth: reconstruction (training frames, input view), novel view (camera of frame
0, training frames), future prediction at the input and at the novel view (future frames).
Without: the future at the input view against the extracted smoke of the real future frames,
and the composite (render over the recovered background) against the real frames.
"""

import json

from wildsmoke.asset.evaluation import evaluate_predictions, render_predictions
from wildsmoke.io.asset import read_cameras, read_frames_of
from wildsmoke.io.atomic import atomic_path
from wildsmoke.io.gt import read_gt_smoke
from wildsmoke.io.h5 import read_h5, write_h5
from wildsmoke.io.provenance import make_provenance
from wildsmoke.io.runlog import progress, start
from wildsmoke.io.video import write_mp4

log = start(snakemake.log[0], "evaluate", snakemake.output, snakemake.threads)
from wildsmoke.core.taichi_runtime import init  # noqa: E402  (after the log: taichi prints at start)

init(snakemake.threads)

c2w, K, width, height, fps, train = read_cameras(snakemake.input.asset)
frames = read_frames_of(snakemake.input.asset, "visual")
total = len(frames)
# the ground truth, checked before the renders
truth = read_gt_smoke(snakemake.input.gt, total, "the evaluate stage") if "gt" in snakemake.input.keys() else None

with progress(total, "rendering") as bar:
    outputs = render_predictions(frames, c2w, K, width, height, on_frame=lambda t: bar.update(1))

(smoke,) = read_h5(snakemake.input.smoke, "smoke")
(video,) = read_h5(snakemake.input.frames, "frames")
background = read_h5(snakemake.input.background, "background")[0] if "background" in snakemake.input.keys() else None
metrics, movies = evaluate_predictions(outputs, smoke, train, truth, background, video)
for name, value in metrics.items():
    log.info("%s: %s", name, value)

provenance = make_provenance("evaluate", dict(snakemake.params.items()), dict(snakemake.input.items()))
write_h5(snakemake.output.predictions, outputs, provenance, attrs={"train_frames": train})
with atomic_path(snakemake.output.metrics) as tmp:
    tmp.write_text(json.dumps({"metrics": metrics, "provenance": provenance}, indent=2, sort_keys=True))
write_mp4(snakemake.output.input_movie, movies["input"], fps)
write_mp4(snakemake.output.novel_movie, movies["novel"], fps)
