"""Where the view prior's gain goes between its training data and a pipeline run: the views of one scene's run
(results/SCENE) made from the extracted smoke or the scene's true smoke, with or without each frame's own points,
by the built-in generator and by the prior, each scored against the ground truth rendered at the view cameras.

Usage: python bench/probe_prior_domain.py SCENE GT_NPZ [WEIGHTS] (on a scene you made, never a scored one)
"""

import sys

import numpy as np

from wildsmoke.io.gt import read_gt
from wildsmoke.io.h5 import read_h5, read_points
from wildsmoke.views.evaluation import evaluate_views
from wildsmoke.views.lift import builtin
from wildsmoke.views.prior_model import load_prior, prior_views
from wildsmoke.views.schedule import ViewsConfig

scene, gt_path = sys.argv[1], sys.argv[2]
weights = sys.argv[3] if len(sys.argv) > 3 else "wildsmoke/views/weights/view_prior.pt"
smoke, alpha = read_h5(f"results/{scene}/smoke.h5", "smoke", "alpha")
c2w, k = read_h5(f"results/{scene}/cameras.h5", "c2w", "K")
points, frame_points = read_points(f"results/{scene}/points.h5")
names = ("c2w", "density", "grid_lo", "voxel", "sigma_scale", "video", "K", "smoke_input", "alpha_input")
gt = read_gt(gt_path, names, len(smoke), "the probe")
model, _ = load_prior(weights)
config = ViewsConfig()
frames = np.arange(0, len(smoke), 4)
print(f"| {scene} input | points | generator | mean smoke PSNR dB | at +-30 dB | change PSNR dB |")
print("|---|---|---|---|---|---|")
for source, (s, a) in {"extracted": (smoke, alpha), "true": (gt["smoke_input"], gt["alpha_input"])}.items():
    s, a = np.asarray(s, np.float32), np.asarray(a, np.float32)
    for own in ("frame points", "initial only"):
        base = builtin(s, a, c2w, k, points, config, frame_points if own == "frame points" else None)
        for name, views in (("builtin", base), ("prior", prior_views(model, base, s, a, c2w, k))):
            metrics, _ = evaluate_views(views.images, views.alpha, views.c2w, config.offsets, c2w, s, a, gt, frames)
            scores = metrics["views"]
            mean = np.mean([v["smoke_psnr"] for v in scores.values()])
            wide = np.mean([scores[o]["smoke_psnr"] for o in ("-30", "30")])
            change = np.mean([v["smoke_change_psnr"] for v in scores.values()])
            print(f"| {source} | {own} | {name} | {mean:.2f} | {wide:.2f} | {change:.2f} |", flush=True)
