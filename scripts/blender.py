"""blender: asset.h5 + its VDB export -> blender/scene.blend (built by Blender), preview.png, report.json."""

import json
import os
import tempfile
from pathlib import Path

from wildsmoke.io.asset import read_cameras, read_grid
from wildsmoke.io.atomic import atomic_path
from wildsmoke.io.blender import build_scene
from wildsmoke.io.h5 import read_attrs, read_h5
from wildsmoke.io.png import write_png
from wildsmoke.io.provenance import make_provenance
from wildsmoke.io.runlog import start

SIM = "sim_"  # prefix of the simulation inputs
log = start(snakemake.log[0], "blender", snakemake.output, snakemake.threads)
vdb_root = Path(snakemake.input.vdb).resolve()
grid, cameras = read_grid(snakemake.input.asset), read_cameras(snakemake.input.asset)
(input_frames,) = read_h5(snakemake.input.frames, "frames")
timing = {"reconstruction": (0, 1.0)}  # (asset frame the sequence starts at, video frames between two files)
for name, path in snakemake.input.items():
    if name.startswith(SIM):
        attrs = read_attrs(path)
        timing[name.removeprefix(SIM)] = (int(attrs["start_frame"]), float(attrs["dt_frames"]))
out = Path(snakemake.output.blend).parent
sequences = {
    name: {
        "first_file": str(vdb_root / name / "density.0001.vdb"),
        "saved_file": "//" + os.path.relpath(vdb_root / name / "density.0001.vdb", out.resolve()),  # Blender's relative path
        "files": len(list((vdb_root / name).glob("density.*.vdb"))),
        "frame_start": start + 1,  # Blender frame 1 is asset frame 0
        "frames_per_file": frames_per_file,
    }
    for name, (start, frames_per_file) in timing.items()
}
for name, entry in sequences.items():
    if entry["frames_per_file"] != 1.0:
        log.warning(
            "%s: one state every %g video frames, played one a Blender frame (%g x the video's speed)",
            name,
            entry["frames_per_file"],
            entry["frames_per_file"],
        )

with tempfile.TemporaryDirectory(prefix=".blender.", dir=out) as work:
    report, preview = build_scene(work, grid, cameras, input_frames, sequences, snakemake.threads)
    os.replace(Path(work) / "scene.blend", snakemake.output.blend)
for frame, iou in report["silhouette_iou"].items():
    log.info("frame %s: silhouette IoU of Cycles against our renderer %.3f", frame, iou)
log.info("blender read back: %s", json.dumps(report["blender"]["volumes"]))
provenance = make_provenance("blender", dict(snakemake.params.items()), dict(snakemake.input.items()))
write_png(snakemake.output.preview, preview, provenance)
report["provenance"] = provenance
with atomic_path(snakemake.output.report) as tmp:
    Path(tmp).write_text(json.dumps(report, indent=1) + "\n")
