"""simulate: asset.h5 + a scenario -> sim/{scenario}.h5, renders from the camera of frame 0 and from the top."""

import json

from wildsmoke.core import taichi_runtime
from wildsmoke.core.device import device_name
from wildsmoke.io.asset import read_cameras, read_grid
from wildsmoke.io.h5 import read_attrs, write_h5
from wildsmoke.io.png import write_png
from wildsmoke.io.provenance import make_provenance
from wildsmoke.io.runlog import progress, start
from wildsmoke.io.video import write_mp4
from wildsmoke.simulate.eulerian.state import solver_device
from wildsmoke.simulate.previews import PREVIEW_FRAMES, simulation_previews
from wildsmoke.simulate.scenarios import Scenario, preview_steps, run, run_summary, simulation_file

log = start(snakemake.log[0], "simulate", snakemake.output, snakemake.threads)
taichi_runtime.init(snakemake.threads)  # taichi ignores OMP_NUM_THREADS: the rule's threads are passed here
device = device_name(solver_device())  # CUDA when taichi runs there
log.info("device: %s", device)
name = snakemake.wildcards.scenario
settings = dict(snakemake.params.scenario)
scenario = Scenario.from_settings(settings)

cameras = read_cameras(snakemake.input.asset)
frame = scenario.start_frame(cameras.train_frames)
density, velocity, origin, voxel = read_grid(snakemake.input.asset, frame)
fps, buoyancy = cameras.fps, float(read_attrs(snakemake.input.asset)["buoyancy"])
log.info("scenario %s from frame %d: %s", name, frame, json.dumps(settings))

with progress(scenario.steps, f"simulate {name}") as bar:
    result = run(scenario, density, velocity, origin, voxel, fps, buoyancy, progress=bar)
for line in run_summary(result):
    log.info("%s", line)

provenance = make_provenance("simulate", dict(snakemake.params.items()), dict(snakemake.input.items()), device)
datasets, attrs = simulation_file(result, scenario, frame, fps)
write_h5(snakemake.output.simulation, datasets, provenance, attrs=attrs, kind="simulation.h5")

shown = preview_steps(scenario.steps, PREVIEW_FRAMES)
with progress(len(shown), "render previews") as bar:
    previews = simulation_previews(
        result, scenario, shown, cameras.c2w[0], cameras.K[0], cameras.width, cameras.height, fps, bar.update
    )
write_mp4(snakemake.output.camera_video, previews.camera, previews.fps)
write_mp4(snakemake.output.top_video, previews.top, previews.fps)
write_png(snakemake.output.preview, previews.strip, provenance)
