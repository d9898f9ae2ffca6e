"""Measure the builtin structure from motion's two trackers (CameraConfig.tracker) against ground truth.

    python bench/measure_tracker.py [--data ../shared/data] [--scenes toy dev_light dev_dense]
                                    [--made o201 h202 r203 o204] [--out bench/results]

Scenes: the provided ones (frames decoded from video.mp4) and scenes made here by
wildsmoke.suite.synthetic (MADE: seeds 201-204, nobody tuned on them; through mp4v like the
provided clips). Masks:
the ground-truth opacity ``alpha_input`` > BACKGROUND_ALPHA, as 0/1. Per scene and tracker:
wildsmoke.cameras.sfm.builtin, scored by wildsmoke.cameras.evaluation.evaluate_cameras (focal
error, median relative rotation error over frame pairs 4 or more apart, share of the initial
points inside the smoke after the pose alignment) and its seconds on one thread. Writes
tracker.md and tracker.json.
"""

import argparse
import json
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from wildsmoke.cameras.evaluation import evaluate_cameras  # noqa: E402
from wildsmoke.cameras.model import CameraConfig  # noqa: E402
from wildsmoke.cameras.sfm import builtin  # noqa: E402
from wildsmoke.io.provenance import measurement_origin  # noqa: E402
from wildsmoke.io.video import read_frames, write_mp4  # noqa: E402
from wildsmoke.suite.synthetic import SceneSpec, synthesize  # noqa: E402

# A pixel is smoke where the ground-truth opacity exceeds this (the reference mask's definition).
BACKGROUND_ALPHA = 0.03
# Scenes made here: 64 frames of 128 px, seeds nobody tuned on.
MADE = {
    "o201": dict(seed=201),
    "h202": dict(seed=202, camera="handheld"),
    "r203": dict(seed=203, camera="rising", pitch_deg=(2.0, 28.0)),
    "o204": dict(seed=204, background="wall", smoke="dense"),
}


def load(name: str, data: Path) -> tuple[np.ndarray, dict]:
    """Frames (T,H,W,3) float in [0,1] and the ground-truth arrays of a provided or made scene."""
    if name in MADE:
        scene = synthesize(SceneSpec(frames=64, size=128, **MADE[name]))
        with tempfile.TemporaryDirectory() as folder:  # lossy like a real clip (and the provided scenes)
            write_mp4(Path(folder) / "video.mp4", scene.video.astype(np.float32) / 255.0, 24.0)
            raw, _ = read_frames(Path(folder) / "video.mp4", len(scene.video))
        return raw.astype(np.float32) / 255.0, scene.gt
    gt = dict(np.load(data / name / "gt.npz"))
    raw, _ = read_frames(data / name / "video.mp4", len(gt["c2w"]))
    return raw.astype(np.float32) / 255.0, gt


def measure(frames: np.ndarray, gt: dict, tracker: str) -> dict:
    masks = (gt["alpha_input"].astype(np.float32) > BACKGROUND_ALPHA).astype(np.float32)
    start = time.perf_counter()
    cams = builtin(frames, masks, replace(CameraConfig(), tracker=tracker))
    seconds = time.perf_counter() - start
    e = evaluate_cameras(cams.c2w, cams.K, cams.points, gt["c2w"], gt["K"], gt["density"], gt["grid_lo"], float(gt["voxel"]))
    return {
        "focal_ratio": float(cams.K[0, 0, 0] / gt["K"][0, 0]),
        "rel_rot_deg": e["rel_rot_err_median_deg"],
        "inside": e["points_inside_frac_pose_aligned"],
        "seconds": seconds,
        "fallback": any("rotation-only" in n for n in cams.notes),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=REPO.parent / "shared" / "data")
    parser.add_argument("--scenes", nargs="*", default=["toy", "dev_light", "dev_dense"])
    parser.add_argument("--made", nargs="*", default=list(MADE))
    parser.add_argument("--out", type=Path, default=REPO / "bench" / "results")
    args = parser.parse_args()
    torch.set_num_threads(1)
    results = {}
    for name in args.made + args.scenes:
        frames, gt = load(name, args.data)
        results[name] = {tracker: measure(frames, gt, tracker) for tracker in ("sift", "klt")}
        print(name, json.dumps(results[name]), flush=True)
    origin = measurement_origin(REPO)
    lines = [
        "# The builtin SfM's trackers against ground truth",
        "",
        f"`python bench/measure_tracker.py`; commit {origin['commit']}, {origin['machine']}, {origin['date']}, one thread.",
        f"Scenes {', '.join(args.made)} made here (wildsmoke.suite.synthetic, {MADE}); masks from the GT opacity.",
        "",
        "| scene | tracker | focal / true | rel. rotation, deg | points inside | rotation-only fallback | s |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, by in results.items():
        for tracker, r in by.items():
            lines.append(
                f"| {name} | {tracker} | {r['focal_ratio']:.3f} | {r['rel_rot_deg']:.2f} | {r['inside']:.2f} | "
                f"{'yes' if r['fallback'] else 'no'} | {r['seconds']:.0f} |"
            )
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "tracker.md").write_text("\n".join(lines) + "\n")
    (args.out / "tracker.json").write_text(json.dumps({"origin": origin, "results": results}, indent=2))


if __name__ == "__main__":
    main()
