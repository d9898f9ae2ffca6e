"""Probe: the particle stages fitted at a smaller long side than the working size (max_side_px).

    python bench/probe_fit_side.py RESULTS_DIR GT_NPZ --sides 256 128 [--out bench/results/fit_side.json]

Reads one scene's finished stage results (smoke.h5, frames.h5, cameras.h5, views.h5, points.h5),
trains the physical and visual particles at each long side with every other setting at its
default, renders them at the working size and scores them against the ground truth as the
evaluate stage does (wildsmoke.asset.evaluation.gt_scores). Prints and writes seconds and PSNR.
"""

import argparse
import dataclasses
import json
import time
from pathlib import Path

import h5py

from wildsmoke.asset.evaluation import gt_scores, render_predictions
from wildsmoke.core.taichi_runtime import init
from wildsmoke.io.gt import read_gt_smoke
from wildsmoke.io.h5 import read_h5
from wildsmoke.io.scene import read_supervision
from wildsmoke.particles.gaussians import Switches
from wildsmoke.particles.pbf.solver import PBFConfig
from wildsmoke.particles.physical import PhysicalConfig, train_physical
from wildsmoke.particles.visual import VisualConfig, train_visual

COLUMNS = ("reconstruction", "novel_view", "future_input_view", "future_novel_view")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("results", type=Path)
    parser.add_argument("gt", type=Path)
    parser.add_argument("--sides", type=int, nargs="+", default=[256, 128])
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    import torch

    torch.set_num_threads(1)
    init(1)
    r = args.results
    with h5py.File(r / "physical.h5") as f:
        train, total = int(f.attrs["train_frames"]), len(f["positions"])
    switches = Switches()
    full, fps = read_supervision(r / "smoke.h5", r / "frames.h5", r / "cameras.h5", r / "views.h5", train, switches)
    (points,) = read_h5(r / "points.h5", "points")
    c2w, K = read_h5(r / "cameras.h5", "c2w", "K")
    truth = read_gt_smoke(args.gt, total, "the probe")
    height, width = full.images.shape[-2:]
    rows = []
    for side in args.sides:
        physical_config = dataclasses.replace(PhysicalConfig(), max_side_px=side)
        visual_config = dataclasses.replace(VisualConfig(), max_side_px=side)
        began = time.perf_counter()
        physical = train_physical(full, points, fps, physical_config, PBFConfig(), switches, total)
        middle = time.perf_counter()
        visual = train_visual(full, points, physical.positions, physical.kernel_radius, visual_config, switches, total)
        ended = time.perf_counter()
        predictions = render_predictions(visual.frames, c2w[:total], K[:total], width, height)
        scores = gt_scores(predictions, truth["smoke_input"], truth["smoke_novel"], train)
        row = {
            "side": side,
            "physical_s": middle - began,
            "visual_s": ended - middle,
            **{key: scores[key]["psnr"] for key in COLUMNS if key in scores},
        }
        rows.append(row)
        print(json.dumps(row), flush=True)
    if args.out:
        args.out.write_text(json.dumps({"results": str(r), "working_size": [height, width], "rows": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
