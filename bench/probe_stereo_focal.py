"""Probe: does the plane-sweep's photo-consistency observe the focal? (issue 23, item 2)

    python bench/probe_stereo_focal.py [--scenes toy dev_light] [--scales 0.9 ... 1.1]

For each scene of ../shared/data and focal scale s, the sweep (wildsmoke/cameras/stereo.py)
runs with the ground-truth poses and s x the true focal (the built-in SfM run with its focal held
at s x the true one, measured in stereo_focal.md, was the hand-written SfM's, since replaced by
COLMAP, which holds no focal). Scores:
the confident share of the background and the mean best matching cost (1 - ZNCC) there. A score
that peaks at s = 1 would let the stereo choose the focal the bundle adjustment cannot observe.
Writes bench/results/stereo_focal.md (+ .json).
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from wildsmoke.cameras.stereo import StereoConfig, plane_sweep_depth  # noqa: E402
from wildsmoke.core.imaging import resize_stack, working_size  # noqa: E402
from wildsmoke.io.provenance import measurement_origin  # noqa: E402
from wildsmoke.io.video import read_frames  # noqa: E402

# As bench/measure_stereo.py: the pipeline's working size, and the ground-truth opacity below which a pixel is background.
MAX_SIZE = 512
BACKGROUND_ALPHA = 0.03


def score(frames, c2w, k, masks, background, config) -> dict:
    depth, confidence = plane_sweep_depth(frames, c2w, k, masks, config)
    ok = background & np.isfinite(depth)
    share = float(ok.sum() / max(int(background.sum()), 1))
    return {"confident_share": share, "mean_confidence": float(confidence[background].mean())}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=REPO.parent / "shared" / "data")
    parser.add_argument("--scenes", nargs="+", default=["toy", "dev_light"])
    parser.add_argument("--scales", nargs="+", type=float, default=[0.92, 0.96, 1.0, 1.04, 1.08])
    parser.add_argument("--out", type=Path, default=REPO / "bench" / "results")
    args = parser.parse_args()
    torch.set_num_threads(1)
    config = StereoConfig()
    results = {}
    for scene in args.scenes:
        gt = np.load(args.data / scene / "gt.npz")
        n = len(gt["c2w"])
        raw, _ = read_frames(args.data / scene / "video.mp4", n)
        size = working_size(raw.shape[1], raw.shape[2], MAX_SIZE)
        frames = resize_stack(raw.astype(np.float32) / 255.0, size)
        background = resize_stack(gt["alpha_input"].astype(np.float32), size) < BACKGROUND_ALPHA
        masks = (~background).astype(np.float32)
        height, width = size
        k_true = gt["K"].astype(np.float64).copy()
        k_true[:2] *= np.array([width / raw.shape[2], height / raw.shape[1]])[:, None]
        rows = {}
        for s in args.scales:
            k = k_true.copy()
            k[0, 0] *= s
            k[1, 1] *= s
            row = {"gt_poses": score(frames, gt["c2w"], np.broadcast_to(k, (n, 3, 3)).copy(), masks, background, config)}
            rows[s] = row
            print(scene, s, json.dumps(row), flush=True)
        results[scene] = {"true_focal_px": float(k_true[0, 0]), "scales": rows}
    origin = measurement_origin(REPO)
    lines = [
        "# Probe: the plane-sweep's photo-consistency against the focal",
        "",
        f"- commit: {origin['commit']}",
        f"- command: python bench/probe_stereo_focal.py --scenes {' '.join(args.scenes)} "
        f"--scales {' '.join(map(str, args.scales))}",
        f"- machine: {origin['machine']}",
        f"- date: {origin['date']}",
        "",
        "Confident share of the background (mean confidence) at s x the true focal, the true poses.",
        "",
        "| scene | s | gt poses |",
        "|---|---|---|",
    ]
    for scene, result in results.items():
        for s, row in result["scales"].items():
            gt_text = "{confident_share:.3f} ({mean_confidence:.3f})".format(**row["gt_poses"])
            lines.append(f"| {scene} | {s} | {gt_text} |")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "stereo_focal.json").write_text(json.dumps({"origin": origin, "results": results}, indent=2))
    (args.out / "stereo_focal.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
