"""How well the built-in cameras observe the focal, on scenes made for it (issue 23 item 2).

Scenes: synthetic clips (wildsmoke.suite.synthetic) with wide, default and long lenses and
orbit / hand-held / crane paths, seeds 401-408, tuned on by nobody. Each is written through
the lossy mp4 the workflow reads (wildsmoke.io.video), masked by its ground-truth opacity
(> REFERENCE_ALPHA), and given to wildsmoke.cameras.sfm.builtin under each strategy (a set of
camera settings). Figures: focal error, median relative rotation error, initial points inside
the smoke after the pose alignment (wildsmoke.cameras.evaluation).

Usage: python bench/probe_focal_calibration.py WORKDIR [--strategies NAME ...] [--scenes NAME ...]
Scenes are cached in WORKDIR (npz + mp4); the table goes to stdout and WORKDIR/focal.json.
"""

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from wildsmoke.cameras.evaluation import evaluate_cameras
from wildsmoke.cameras.model import CameraConfig
from wildsmoke.cameras.sfm import builtin
from wildsmoke.io.video import read_clip, write_mp4
from wildsmoke.suite.synthetic import REFERENCE_ALPHA, SceneSpec, synthesize

SCENES = {
    "wide_orbit": SceneSpec(seed=401, focal=0.9),
    "long_orbit_dense": SceneSpec(seed=402, focal=1.8, smoke="dense", radius=(2.6, 2.6)),
    "handheld": SceneSpec(seed=403, camera="handheld"),
    "rising_sky": SceneSpec(seed=404, focal=1.5, camera="rising", background="sky", pitch_deg=(2.0, 28.0)),
    "short_arc": SceneSpec(seed=405, azimuth_deg=(-90.0, -70.0)),
    "wall_orbit_dense": SceneSpec(seed=406, focal=1.1, smoke="dense", background="wall"),
    "bright_orbit": SceneSpec(seed=407, focal=1.4, background="bright"),
    "orbit_dense": SceneSpec(seed=408, smoke="dense"),
}

# Camera settings tried (CameraConfig fields); "default" is the settings as they are.
STRATEGIES = {"default": {}}


def dust3r_file(workdir: Path, name: str) -> Path:
    """Where :func:`scene_arrays` caches a scene's dust3r.npz (the exact pointmaps, DESIGN.md)."""
    return workdir / f"{name}_dust3r.npz"


def scene_arrays(workdir: Path, name: str) -> tuple[np.ndarray, np.ndarray, dict]:
    """(frames (T,H,W,3) float in [0,1] as decoded from the mp4, masks (T,H,W), gt arrays); the
    scene's DUSt3R-like alignment is cached beside them (:func:`dust3r_file`)."""
    spec = SCENES[name]
    npz, mp4 = workdir / f"{name}.npz", workdir / f"{name}.mp4"
    if not (npz.exists() and dust3r_file(workdir, name).exists()):
        scene = synthesize(spec)
        write_mp4(mp4, scene.video.astype(np.float32) / 255.0, spec.fps)
        keep = ("K", "c2w", "density", "grid_lo", "voxel", "alpha_input")
        np.savez_compressed(npz, **{k: scene.gt[k] for k in keep})
        np.savez_compressed(dust3r_file(workdir, name), **scene.dust3r)
    gt = dict(np.load(npz))
    frames = read_clip(mp4, spec.frames, spec.size).frames
    masks = (gt["alpha_input"] > REFERENCE_ALPHA).astype(np.float32)
    return frames, masks, gt


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("workdir", type=Path)
    parser.add_argument("--strategies", nargs="+", default=list(STRATEGIES))
    parser.add_argument("--scenes", nargs="+", default=list(SCENES))
    args = parser.parse_args()
    args.workdir.mkdir(parents=True, exist_ok=True)
    out = args.workdir / "focal.json"
    rows = json.loads(out.read_text()) if out.exists() else {}
    print("| scene | true focal x W | strategy | focal error | rel. rotation deg | points inside | s |")
    print("|---|---|---|---|---|---|---|")
    for name in args.scenes:
        frames, masks, gt = scene_arrays(args.workdir, name)
        side = max(frames.shape[1:3])
        for strategy in args.strategies:
            start = time.time()
            cameras = builtin(frames, masks, replace(CameraConfig(), stereo_size=0, **STRATEGIES[strategy]))
            score = evaluate_cameras(
                cameras.c2w, cameras.K, cameras.points, gt["c2w"], gt["K"], gt["density"], gt["grid_lo"], float(gt["voxel"])
            )
            row = {
                "true_focal": float(gt["K"][0, 0] / side),
                "focal_err": float(cameras.K[0, 0, 0] / gt["K"][0, 0] - 1.0),
                "rel_rot_deg": score["rel_rot_err_median_deg"],
                "inside": score["points_inside_frac_pose_aligned"],
                "seconds": time.time() - start,
            }
            rows.setdefault(name, {})[strategy] = row
            print(
                f"| {name} | {row['true_focal']:.2f} | {strategy} | {row['focal_err']:+.3f} | {row['rel_rot_deg']:.2f} | "
                f"{row['inside']:.3f} | {row['seconds']:.0f} |",
                flush=True,
            )
            out.write_text(json.dumps(rows, indent=1))
    for strategy in args.strategies:
        errs = [abs(rows[n][strategy]["focal_err"]) for n in args.scenes if strategy in rows.get(n, {})]
        inside = [rows[n][strategy]["inside"] for n in args.scenes if strategy in rows.get(n, {})]
        rot = [rows[n][strategy]["rel_rot_deg"] for n in args.scenes if strategy in rows.get(n, {})]
        print(
            f"| all | | {strategy} | median {np.median(errs):.3f}, max {np.max(errs):.3f} | median {np.median(rot):.2f} | "
            f"median {np.median(inside):.3f}, min {np.min(inside):.3f} | |"
        )


if __name__ == "__main__":
    main()
