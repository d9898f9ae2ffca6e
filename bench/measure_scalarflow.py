"""ScalarFlow real plume: reconstruct from train00 alone, score the render at train02's camera.

    snakemake --cores 2 results/scalarflow/metrics.json --configfile config.yaml bench/scalarflow.yaml
    python bench/measure_scalarflow.py [--out bench/results]

train02 is mapped into the reconstruction's world by the similarity the cameras stage stored
(``source_to_world``); its frames (grey, smoke on black) are compared with the render at that
camera: training frames give the real novel-view PSNR, the rest the future prediction at the
novel view. The future at the input view comes from the evaluate stage's metrics.json.
"""

import argparse
import json
import sys
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "data" / "scalarflow"
sys.path.insert(0, str(REPO))

from wildsmoke.asset.evaluation import render_predictions, score  # noqa: E402
from wildsmoke.core.geometry import intrinsics  # noqa: E402
from wildsmoke.io.asset import read_frames_of  # noqa: E402
from wildsmoke.io.h5 import read_attrs, read_h5  # noqa: E402
from wildsmoke.io.video import read_frames  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--results", type=Path, default=REPO / "results" / "scalarflow")
    parser.add_argument("--out", type=Path, default=REPO / "bench" / "results")
    args = parser.parse_args()
    from wildsmoke.core.taichi_runtime import init

    init(2)
    info = json.loads((SHARED / "info.json").read_text())
    held_out = next(v for v in info["test_videos"] + info["train_videos"] if v["file_name"] == "train02.mp4")
    attrs = read_attrs(args.results / "cameras.h5")
    width, height = int(attrs["width"]), int(attrs["height"])
    (sim,) = read_h5(args.results / "cameras.h5", "source_to_world")
    scale = float(np.cbrt(np.linalg.det(sim[:3, :3])))
    c2w = sim @ np.asarray(held_out["transform_matrix"], np.float64)
    c2w[:3, :3] /= scale  # keep the rotation orthonormal; the centre is scaled by the similarity
    source_w = held_out["camera_hw"][1]
    focal = 0.5 * source_w / np.tan(0.5 * held_out["camera_angle_x"]) * width / source_w
    K = intrinsics(focal, focal, width / 2, height / 2)
    frames = read_frames_of(args.results / "asset.h5", "visual")
    total = len(frames)
    train = int(read_attrs(args.results / "asset.h5")["train_frames"])
    renders = render_predictions(frames, np.repeat(c2w[None], total, 0), np.repeat(K[None], total, 0), width, height)[
        "input_view"
    ]
    video, _ = read_frames(SHARED / "train02.mp4", total)
    truth = (
        np.stack([cv2.resize(f, (width, height), interpolation=cv2.INTER_AREA) for f in video]).astype(np.float32).mean(-1)
        / 255.0
    )
    metrics = json.loads((args.results / "metrics.json").read_text())["metrics"]
    result = {
        "novel_view_train02": score(renders[:train], truth[:train]),
        "future_novel_view_train02": score(renders[train:], truth[train:]),
        "future_input_view_vs_extracted": metrics["future_input_vs_extracted"],
        "reconstruction_vs_extracted": metrics["reconstruction_vs_extracted"],
        "working_size": [width, height],
        "frames": {"train": train, "total": total},
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "scalarflow.json").write_text(json.dumps(result, indent=2))
    print(json.dumps(result, indent=2))
    strip = np.concatenate(
        [np.concatenate([renders[t], truth[t]], axis=1) for t in np.linspace(0, total - 1, 6).astype(int)], axis=1
    )
    cv2.imwrite(str(args.out / "scalarflow_train02.png"), (np.clip(strip, 0, 1) * 255).astype(np.uint8))


if __name__ == "__main__":
    main()
