"""synthesize: a synthetic scene -> results/synthetic/{name}/ video.mp4, gt.npz, dust3r.npz, reference_mask.png, scene.yaml."""

import time

import numpy as np
import yaml

from wildsmoke.io.atomic import atomic_path
from wildsmoke.io.png import write_png
from wildsmoke.io.provenance import make_provenance
from wildsmoke.io.runlog import progress, start
from wildsmoke.io.video import write_mp4
from wildsmoke.suite.synthetic import Scene, SceneSpec, synthesize

log = start(snakemake.log[0], "synthesize", snakemake.output, snakemake.threads)

spec = SceneSpec.from_settings(snakemake.params.settings)
log.info("%s", spec)
began = time.perf_counter()
with progress(spec.frames, "synthesizing") as bar:
    scene: Scene = synthesize(spec, progress=bar)
seconds = time.perf_counter() - began
log.info("made in %.1f s", seconds)

provenance = make_provenance("synthesize", dict(snakemake.params.items()), {})
for name, arrays in (("gt", scene.gt), ("dust3r", scene.dust3r)):
    with atomic_path(snakemake.output[name]) as tmp:
        with open(tmp, "wb") as handle:  # a file object: savez would add ".npz" to the temporary's name
            np.savez_compressed(handle, **arrays)
write_png(snakemake.output.reference_mask, np.where(scene.reference_mask, 255, 0).astype(np.uint8), provenance)
write_mp4(snakemake.output.video, scene.video.astype(np.float32) / 255.0, spec.fps)
total, train = snakemake.params.frames
summary = {
    "seed": spec.seed,
    "kind": spec.smoke,
    "frames": total,
    "train_frames": train,
    "future_frames": total - train,
    "size": spec.size,
    "fps": spec.fps,
    "camera_convention": "OpenGL c2w, looks along -z, y up",
    "made_in_s": round(seconds, 1),
    "spec": {k: list(v) if isinstance(v, tuple) else v for k, v in vars(spec).items()},
}
with atomic_path(snakemake.output.scene) as tmp:
    tmp.write_text(yaml.safe_dump(summary, sort_keys=False))
