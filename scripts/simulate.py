"""simulate: asset.h5 + a scenario -> sim/{scenario}.h5, renders from the camera of frame 0 and from the top."""

import json

import numpy as np

from wildsmoke import taichi_runtime
from wildsmoke.io.h5 import open_h5, write_h5
from wildsmoke.io.png import write_png
from wildsmoke.io.provenance import make_provenance
from wildsmoke.io.runlog import progress, set_threads, start
from wildsmoke.io.video import write_mp4
from wildsmoke.preview import letterbox, strip
from wildsmoke.simulation import Scenario, cfl_summary, preview_steps, run, top_view
from wildsmoke.views import render_density

PREVIEW_FRAMES = 48  # states shown in each MP4
PREVIEW_LONG_SIDE = 256  # px of the camera render's long side
PREVIEW_PEAK_OPTICAL_DEPTH = 3.0  # the start state's densest column is this opaque in the preview
DEPTH_FLOOR = 1e-8  # an empty start state renders with this column depth instead of 0
BRIGHTNESS_FLOOR = 1e-6  # camera renders are divided by their maximum, floored here (an empty render stays black)

log = start(snakemake.log[0], "simulate", snakemake.output)
set_threads(snakemake.threads)
taichi_runtime.init(snakemake.threads)  # taichi ignores OMP_NUM_THREADS: the rule's threads are passed here
name = snakemake.wildcards.scenario
settings = dict(snakemake.params.scenario)
scenario = Scenario.from_settings(settings)

with open_h5(snakemake.input.asset) as f:
    train = int(f.attrs["train_frames"])
    frame = train - 1 if scenario.frame is None else scenario.frame
    density = f["grid/density"][frame]
    velocity = f["grid/velocity"][frame]
    origin, voxel = f["grid"].attrs["origin"], float(f["grid"].attrs["voxel_size"])
    fps = float(f["cameras"].attrs["fps"])
    width, height = int(f["cameras"].attrs["width"]), int(f["cameras"].attrs["height"])
    c2w, K = f["cameras/c2w"][0], f["cameras/K"][0]
    buoyancy = float(f.attrs["buoyancy"])
log.info("scenario %s from frame %d: %s", name, frame, json.dumps(settings))

with progress(scenario.steps, f"simulate {name}") as bar:
    result = run(scenario, density, velocity, origin, voxel, fps, buoyancy, progress=bar)
log.info("grid %s, operators %s; %s; CG iterations per step median %d, max %d", result["density"].shape[1:],
         result["operators"], cfl_summary(result["cfl"], result["substeps"]),
         int(np.median(result["cg_iterations"])), int(result["cg_iterations"].max()))
mass = result["density"].reshape(len(result["density"]), -1).sum(axis=1)
log.info("density sum: start %.6g, end %.6g", mass[0], mass[-1])

provenance = make_provenance("simulate", dict(snakemake.params.items()), dict(snakemake.input.items()))
effects = result["effects"]
write_h5(
    snakemake.output.simulation,
    {"density": result["density"], "velocity": result["velocity"].astype(np.float32),
     "cg_iterations": result["cg_iterations"], "substeps": result["substeps"], "cfl": result["cfl"]},
    provenance,
    attrs={"origin": result["origin"], "voxel_size": voxel,
           "layout": "cell (i,j,k) centre = origin + (i+0.5, j+0.5, k+0.5) * voxel_size; y up",
           "up_axis": "y", "fps": fps, "start_frame": frame, "steps": scenario.steps, "dt_frames": scenario.dt,
           "operators": json.dumps(result["operators"]),
           "buoyancy_cells_per_frame2": -1.0 if effects.buoyancy is None else effects.buoyancy},
    dataset_attrs={
        "density": {"units": "as the asset's /grid/density", "shape": "(S, X, Y, Z), S = steps + 1, 0 = the start"},
        "velocity": {"units": "world units per second, cell-centred", "shape": "(S, X, Y, Z, 3)"},
        "cg_iterations": {"units": "pressure CG iterations of each step (all substeps)", "shape": "(steps,)"},
        "substeps": {"units": "substeps of each step (CFL)", "shape": "(steps,)"},
        "cfl": {"units": "max |u| dt in cells at the start of each step", "shape": "(steps,)"},
    },
)

shown = preview_steps(scenario.steps, PREVIEW_FRAMES)
scale = PREVIEW_LONG_SIDE / max(width, height)
size = max(1, round(width * scale)), max(1, round(height * scale))
k_preview = np.diag([size[0] / width, size[1] / height, 1.0]) @ K
column = float(result["density"][0].sum(axis=2).max()) * voxel
sigma = PREVIEW_PEAK_OPTICAL_DEPTH / max(column, DEPTH_FLOOR)
camera = []
with progress(len(shown), "render previews") as bar:
    for s in shown:
        camera.append(render_density(result["density"][s], result["origin"], voxel, sigma, c2w, k_preview, size[1], size[0])[0])
        bar.update(1)
camera = np.stack(camera)
camera = camera / max(float(camera.max()), BRIGHTNESS_FLOOR)
top = top_view(result["density"][shown], scenario.obstacle)
preview_fps = fps * (len(shown) - 1) / (scenario.steps * scenario.dt)  # plays in the simulation's own time
write_mp4(snakemake.output.camera_video, camera, preview_fps)
write_mp4(snakemake.output.top_video, top, preview_fps)
write_png(snakemake.output.preview, strip([camera, letterbox(top, *camera.shape[1:])]), provenance)
