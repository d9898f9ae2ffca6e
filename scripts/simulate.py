"""simulate: asset.h5 + a scenario -> sim/{scenario}.h5, renders from the camera of frame 0 and from the top."""

import json

import numpy as np

from wildsmoke.core import taichi_runtime
from wildsmoke.core.preview import letterbox, strip
from wildsmoke.io.asset import read_cameras, read_grid
from wildsmoke.io.h5 import read_attrs, write_h5
from wildsmoke.io.png import write_png
from wildsmoke.io.provenance import make_provenance
from wildsmoke.io.runlog import progress, set_threads, start
from wildsmoke.io.video import write_mp4
from wildsmoke.simulate.previews import PREVIEW_FRAMES, camera_previews
from wildsmoke.simulate.scenarios import Scenario, cfl_summary, preview_steps, run, top_view

log = start(snakemake.log[0], "simulate", snakemake.output)
set_threads(snakemake.threads)
taichi_runtime.init(snakemake.threads)  # taichi ignores OMP_NUM_THREADS: the rule's threads are passed here
name = snakemake.wildcards.scenario
settings = dict(snakemake.params.scenario)
scenario = Scenario.from_settings(settings)

cameras = read_cameras(snakemake.input.asset)
frame = cameras.train_frames - 1 if scenario.frame is None else scenario.frame
density, velocity, origin, voxel = read_grid(snakemake.input.asset, frame)
fps, buoyancy = cameras.fps, float(read_attrs(snakemake.input.asset)["buoyancy"])
log.info("scenario %s from frame %d: %s", name, frame, json.dumps(settings))

with progress(scenario.steps, f"simulate {name}") as bar:
    result = run(scenario, density, velocity, origin, voxel, fps, buoyancy, progress=bar)
log.info(
    "grid %s, operators %s; %s; CG iterations per step median %d, max %d",
    result["density"].shape[1:],
    result["operators"],
    cfl_summary(result["cfl"], result["substeps"]),
    int(np.median(result["cg_iterations"])),
    int(result["cg_iterations"].max()),
)
mass = result["density"].reshape(len(result["density"]), -1).sum(axis=1)
log.info("density sum: start %.6g, end %.6g", mass[0], mass[-1])

provenance = make_provenance("simulate", dict(snakemake.params.items()), dict(snakemake.input.items()))
effects = result["effects"]
write_h5(
    snakemake.output.simulation,
    {
        "density": result["density"],
        "velocity": result["velocity"].astype(np.float32),
        "cg_iterations": result["cg_iterations"],
        "substeps": result["substeps"],
        "cfl": result["cfl"],
    },
    provenance,
    attrs={
        "origin": result["origin"],
        "voxel_size": voxel,
        "layout": "cell (i,j,k) centre = origin + (i+0.5, j+0.5, k+0.5) * voxel_size; y up",
        "up_axis": "y",
        "fps": fps,
        "start_frame": frame,
        "steps": scenario.steps,
        "dt_frames": scenario.dt,
        "operators": json.dumps(result["operators"]),
        "buoyancy_cells_per_frame2": -1.0 if effects.buoyancy is None else effects.buoyancy,
    },
    kind="simulation.h5",
)

shown = preview_steps(scenario.steps, PREVIEW_FRAMES)
with progress(len(shown), "render previews") as bar:
    camera = camera_previews(
        result["density"], result["origin"], voxel, cameras.c2w[0], cameras.K[0], cameras.width, cameras.height, shown, bar.update
    )
top = top_view(result["density"][shown], scenario.obstacle)
preview_fps = fps * (len(shown) - 1) / (scenario.steps * scenario.dt)  # plays in the simulation's own time
write_mp4(snakemake.output.camera_video, camera, preview_fps)
write_mp4(snakemake.output.top_video, top, preview_fps)
write_png(snakemake.output.preview, strip([camera, letterbox(top, *camera.shape[1:])]), provenance)
