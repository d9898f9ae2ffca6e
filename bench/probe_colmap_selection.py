"""Which of several COLMAP mappings to keep (issue 23 item 2: the focal observed, not assumed).

The built-in cameras run COLMAP's mapping ``colmap_runs`` times on the same matches and keep the
median-focal model (wildsmoke.cameras.colmap._consensus). This probe runs RUNS seeds on each scene
of bench/probe_focal_calibration.py (made for it, tuned on by nobody), records each model's focal
error against the truth and what COLMAP reports about it (registered keyframes, 3D points,
observations, mean track length, mean reprojection error), and scores selection rules on the
focal error.

Usage: python bench/probe_colmap_selection.py WORKDIR [--scenes NAME ...] [--results DIR ...]
WORKDIR holds the scene cache of probe_focal_calibration.py; --results adds workflow results
folders (frames.h5, masks.h5 and the scene's gt.npz by --gt) to report, not to choose on.
"""

import argparse
import json
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pycolmap

from bench.probe_focal_calibration import SCENES, scene_arrays
from wildsmoke.cameras import colmap
from wildsmoke.cameras.model import CameraConfig
from wildsmoke.cameras.sfm import resize_masks
from wildsmoke.io.h5 import read_h5

RUNS = 8


def run_stats(frames: np.ndarray, masks: np.ndarray, true_focal_px: float, config: CameraConfig) -> list[dict]:
    """Per seed 0..RUNS-1: the largest model's focal error and COLMAP's statistics of it."""
    t_n, height, width = frames.shape[:3]
    smoke = resize_masks(masks, height, width) > config.mask_threshold
    kf = np.unique(np.round(np.linspace(0, t_n - 1, min(t_n, max(3, config.max_keyframes)))).astype(int))
    size = colmap.feature_frame_size(height, width, config)
    scale = size[0] / width
    pycolmap.logging.minloglevel = colmap.COLMAP_LOG_LEVEL
    with tempfile.TemporaryDirectory() as folder:
        root = Path(folder)
        names = colmap._write_inputs(root, frames[kf], smoke[kf], config, size)
        database = colmap._features_and_matches(pycolmap, root, names, config)

        def one(seed: int) -> dict:
            model = colmap._largest_model(pycolmap, root, database, seed, len(kf))
            if model is None:
                return {"seed": seed, "registered": 0}
            return {
                "seed": seed,
                "focal_err": colmap._focal_px(model) / scale / true_focal_px - 1.0,
                "registered": model.num_reg_images(),
                "points": model.num_points3D(),
                "observations": model.compute_num_observations(),
                "track": model.compute_mean_track_length(),
                "error_px": model.compute_mean_reprojection_error() / scale,
            }

        with ThreadPoolExecutor(2) as pool:
            return list(pool.map(one, range(RUNS)))


KEYS = {
    "min_error": lambda r: r["error_px"],
    "most_points": lambda r: -r["points"],
    "most_observations": lambda r: -r["observations"],
    "longest_track": lambda r: -r["track"],
}


MEDIANS = (3, 4, 5, 6, 8)  # the median-focal model of the first k runs (five: what the workflow keeps)


def select(runs: list[dict], rule: str) -> dict | None:
    """The run a rule keeps (median<k>: of the first k; the others: of the first five), among those
    registering at least CONSENSUS_SHARE of the most, as wildsmoke.cameras.colmap._consensus."""
    pool = runs[: int(rule[6:])] if rule.startswith("median") else runs[:5]
    most = max(r["registered"] for r in pool)
    kept = [r for r in pool if r["registered"] and r["registered"] >= colmap.CONSENSUS_SHARE * most]
    if not kept:
        return None
    if rule.startswith("median"):
        return sorted(kept, key=lambda r: r["focal_err"])[(len(kept) - 1) // 2]
    return min(kept, key=KEYS[rule])


RULES = (*(f"median{k}" for k in MEDIANS), *KEYS)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("workdir", type=Path)
    parser.add_argument("--scenes", nargs="+", default=list(SCENES))
    parser.add_argument("--results", nargs="*", type=Path, default=[])
    parser.add_argument("--gt", nargs="*", type=Path, default=[])
    args = parser.parse_args()
    config = CameraConfig()
    out = args.workdir / "selection.json"
    rows = json.loads(out.read_text()) if out.exists() else {}
    for name in args.scenes:
        if name not in rows:
            frames, masks, gt = scene_arrays(args.workdir, name)
            rows[name] = run_stats(frames, masks, float(gt["K"][0, 0]), config)
            out.write_text(json.dumps(rows, indent=1))
    for folder, gt_file in zip(args.results, args.gt):
        name = f"reported:{folder.name}"
        if name not in rows:
            (frames,) = read_h5(folder / "frames.h5", "frames")
            (masks,) = read_h5(folder / "masks.h5", "masks")
            gt = np.load(gt_file)
            true_focal = float(gt["K"][0, 0]) * frames.shape[2] / gt["video"].shape[2]
            rows[name] = run_stats(frames, masks, true_focal, config)
            out.write_text(json.dumps(rows, indent=1))
    print("| scene | " + " | ".join(RULES) + " | focal error of each run |")
    print("|---|" + "---|" * (len(RULES) + 1))
    chosen = {rule: [] for rule in RULES}
    for name, runs in rows.items():
        cells = []
        for rule in RULES:
            pick = select(runs, rule)
            err = abs(pick["focal_err"]) if pick else float("nan")
            cells.append(f"{err:.3f}")
            if not name.startswith("reported:"):
                chosen[rule].append(err)
        each = ", ".join(f"{r['focal_err']:+.3f}" if r["registered"] else "-" for r in runs)
        print(f"| {name} | " + " | ".join(cells) + f" | {each} |")
    print(
        "| own scenes: median, mean | "
        + " | ".join(f"{np.nanmedian(v):.3f}, {np.nanmean(v):.3f}" for v in chosen.values())
        + " | |"
    )


if __name__ == "__main__":
    main()
