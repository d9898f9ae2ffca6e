"""Measure the plane-sweep depth (wildsmoke.cameras.stereo) against DUSt3R's exact pointmaps.

    python bench/measure_stereo.py [--data ../shared/data] [--scenes toy dev_light dev_dense]
                                   [--out bench/results] [--threads 1]

Per scene: the clip's frames (read_frames, resized to the working size at max_size 512), the
smoke masks the reference annotation defines (ground-truth opacity ``alpha_input`` >
BACKGROUND_ALPHA, as 0/1: what the propagated masks approximate), and depth from (a) the
ground-truth cameras (gt.npz c2w, K) and (b) the built-in structure from motion
(wildsmoke.cameras.sfm.builtin on those frames and masks). Reference: the depth of
``dust3r.npz`` (wildsmoke.cameras.pointmaps.dust3r_geometry, DUSt3R's frame and scale). Depth
is compared on the background (alpha < BACKGROUND_ALPHA and a reference depth) after one
per-scene scale, the median of depth / reference there. Reported: the median relative error
and the share within 5% of the confident pixels, the confident share of the background, and
the seconds per frame of the sweep on ``--threads`` threads. Writes stereo.md and stereo.json.
"""

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from wildsmoke.cameras.model import CameraConfig  # noqa: E402
from wildsmoke.cameras.pointmaps import dust3r_geometry  # noqa: E402
from wildsmoke.cameras.sfm import builtin  # noqa: E402
from wildsmoke.cameras.stereo import StereoConfig, plane_sweep_depth  # noqa: E402
from wildsmoke.core.imaging import resize_stack, working_size  # noqa: E402
from wildsmoke.io.dust3r import read_dust3r  # noqa: E402
from wildsmoke.io.provenance import measurement_origin  # noqa: E402
from wildsmoke.io.video import read_frames  # noqa: E402

# The pipeline's working size (ingest.max_size); these clips are smaller, so unchanged.
MAX_SIZE = 512
# A pixel is background where the ground-truth opacity is below this (the README's definition
# of the reference mask's smoke: opacity > 0.03).
BACKGROUND_ALPHA = 0.03
# "Within" tolerance of the relative depth error.
WITHIN = 0.05


def depth_scores(depth: np.ndarray, reference: np.ndarray, background: np.ndarray) -> dict:
    """Median relative error, share within WITHIN (of the confident background), confident share, after one median scale."""
    ok = background & np.isfinite(depth) & np.isfinite(reference)
    n_background = int((background & np.isfinite(reference)).sum())
    if not ok.any():
        return {"median_rel_error": None, "within_5pc": None, "confident_share": 0.0, "scale": None}
    ratio = depth[ok].astype(np.float64) / reference[ok]
    scale = float(np.median(ratio))
    error = np.abs(ratio / scale - 1.0)
    return {
        "median_rel_error": float(np.median(error)),
        "within_5pc": float(np.mean(error < WITHIN)),
        "within_5pc_of_background": float(np.sum(error < WITHIN) / max(n_background, 1)),
        "confident_share": float(ok.sum() / max(n_background, 1)),
        "scale": scale,
    }


def measure_scene(folder: Path, config: StereoConfig) -> dict:
    gt = np.load(folder / "gt.npz")
    n = len(gt["c2w"])
    raw, _ = read_frames(folder / "video.mp4", n)
    size = working_size(raw.shape[1], raw.shape[2], MAX_SIZE)
    frames = resize_stack(raw.astype(np.float32) / 255.0, size)
    alpha = resize_stack(gt["alpha_input"].astype(np.float32), size)
    height, width = size
    arrays = read_dust3r(folder / "dust3r.npz", n)
    geometry = dust3r_geometry(arrays["poses"], arrays["focals"], arrays["pp"], arrays["pts3d"], arrays["conf"], (width, height))
    background = alpha < BACKGROUND_ALPHA
    masks = (~background).astype(np.float32)
    k_gt = gt["K"].astype(np.float64).copy()
    k_gt[:2] *= np.array([width / raw.shape[2], height / raw.shape[1]])[:, None]
    start = time.perf_counter()
    cameras = builtin(frames, masks, CameraConfig())
    sfm_s = time.perf_counter() - start
    out = {"frames": n, "size": [width, height], "sfm_s": sfm_s, "builtin_notes": list(cameras.notes)}
    for name, (c2w, k) in {"gt_cameras": (gt["c2w"], k_gt), "builtin_cameras": (cameras.c2w, cameras.K)}.items():
        start = time.perf_counter()
        depth, confidence = plane_sweep_depth(frames, c2w, k, masks, config)
        seconds = time.perf_counter() - start
        scores = depth_scores(depth, geometry.depth, background)
        scores["s_per_frame"] = seconds / n
        scores["mean_confidence"] = float(confidence[background].mean())
        out[name] = scores
        print(folder.name, name, json.dumps(scores), flush=True)
    return out


def fmt(value, pattern):
    return "n/a" if value is None else pattern.format(value)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=REPO.parent / "shared" / "data")
    parser.add_argument("--scenes", nargs="+", default=["toy", "dev_light", "dev_dense"])
    parser.add_argument("--out", type=Path, default=REPO / "bench" / "results")
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    config = StereoConfig()
    results = {scene: measure_scene(args.data / scene, config) for scene in args.scenes}
    origin = measurement_origin(REPO)
    command = f"python bench/measure_stereo.py --scenes {' '.join(args.scenes)} --threads {args.threads}"
    lines = [
        "# Plane-sweep depth of the background against DUSt3R's exact pointmaps",
        "",
        f"- commit: {origin['commit']}",
        f"- command: {command}",
        f"- machine: {origin['machine']}",
        f"- date: {origin['date']}",
        f"- settings: StereoConfig() defaults {config}",
        "",
        f"Background: ground-truth opacity < {BACKGROUND_ALPHA} with a DUSt3R depth; masks (SfM and sweep): the rest.",
        "One median scale per scene and camera set. Error and within-5% are over the confident background pixels;",
        "'within 5% of bg' counts them over the whole background; s/frame: the sweep alone, one thread.",
        "",
        "| scene | cameras | median rel. error | within 5% | within 5% of bg | confident share | s/frame |",
        "|---|---|---|---|---|---|---|",
    ]
    for scene, result in results.items():
        for name in ("gt_cameras", "builtin_cameras"):
            r = result[name]
            lines.append(
                f"| {scene} | {name.split('_')[0]} | {fmt(r['median_rel_error'], '{:.4f}')} | {fmt(r['within_5pc'], '{:.3f}')} "
                f"| {fmt(r.get('within_5pc_of_background'), '{:.3f}')} | {r['confident_share']:.3f} | {r['s_per_frame']:.2f} |"
            )
    lines.append("")
    for scene, result in results.items():
        notes = "; ".join(result["builtin_notes"]) or "none"
        size = f"{result['size'][0]}x{result['size'][1]}"
        lines.append(f"- {scene}: {result['frames']} frames {size}, SfM {result['sfm_s']:.0f} s, notes: {notes}")
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "stereo.md").write_text("\n".join(lines) + "\n")
    payload = {"origin": origin, "command": command, "config": repr(config), "scenes": results}
    (args.out / "stereo.json").write_text(json.dumps(payload, indent=1, sort_keys=True) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
