"""Probe: what the plane sweep's depth planes cost and buy (issue 23, item 5: the geometry stage's time).

    python bench/probe_stereo_planes.py WORKDIR [--planes 96 64 48 32] [--scenes NAME ...]

On the scenes of bench/probe_focal_calibration.py (seeds 401-408, made once into WORKDIR by its
scene_arrays, with their dust3r.npz), the sweep
(wildsmoke.cameras.stereo.plane_sweep_depth) runs with the ground-truth cameras, the masks of the
ground-truth opacity and each number of planes, and is scored as bench/measure_stereo.py scores
it (median relative error and share within 5% of the confident background, confident share,
seconds a frame on one thread). Table to stdout and WORKDIR/stereo_planes.json.
"""

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

BENCH = Path(__file__).resolve().parent
sys.path.insert(0, str(BENCH.parent))
sys.path.insert(0, str(BENCH))

from measure_stereo import BACKGROUND_ALPHA, depth_scores  # noqa: E402
from probe_focal_calibration import SCENES, dust3r_file, scene_arrays  # noqa: E402

from wildsmoke.cameras.pointmaps import dust3r_geometry  # noqa: E402
from wildsmoke.cameras.stereo import StereoConfig, plane_sweep_depth  # noqa: E402
from wildsmoke.io.dust3r import read_dust3r  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("workdir", type=Path)
    parser.add_argument("--planes", nargs="+", type=int, default=[96, 64, 48, 32])
    parser.add_argument("--scenes", nargs="+", default=list(SCENES))
    args = parser.parse_args()
    torch.set_num_threads(1)
    out = args.workdir / "stereo_planes.json"
    rows = json.loads(out.read_text()) if out.exists() else {}
    print("| scene | planes | median rel. error | within 5% | confident share | s/frame |")
    print("|---|---|---|---|---|---|")
    for name in args.scenes:
        frames, masks, gt = scene_arrays(args.workdir, name)
        n, height, width = frames.shape[:3]
        arrays = read_dust3r(dust3r_file(args.workdir, name), n)
        alignment = [arrays[key] for key in ("poses", "focals", "pp", "pts3d", "conf")]
        reference = dust3r_geometry(*alignment, (width, height))
        background = gt["alpha_input"] < BACKGROUND_ALPHA
        for planes in args.planes:
            start = time.perf_counter()
            depth, _ = plane_sweep_depth(frames, gt["c2w"], gt["K"], masks, StereoConfig(planes=planes))
            scores = depth_scores(depth, reference.depth, background)
            scores["s_per_frame"] = (time.perf_counter() - start) / n
            rows.setdefault(name, {})[str(planes)] = scores
            print(
                f"| {name} | {planes} | {scores['median_rel_error']:.4f} | {scores['within_5pc']:.3f} | "
                f"{scores['confident_share']:.3f} | {scores['s_per_frame']:.2f} |",
                flush=True,
            )
            out.write_text(json.dumps(rows, indent=1))
    for planes in args.planes:
        done = [rows[n][str(planes)] for n in args.scenes if str(planes) in rows.get(n, {})]
        print(
            f"| median | {planes} | {np.median([r['median_rel_error'] for r in done]):.4f} | "
            f"{np.median([r['within_5pc'] for r in done]):.3f} | {np.median([r['confident_share'] for r in done]):.3f} | "
            f"{np.median([r['s_per_frame'] for r in done]):.2f} |"
        )


if __name__ == "__main__":
    main()
