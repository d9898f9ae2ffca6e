"""Where the initial smoke points' axis sits: triangulated from the masks' chords, or where the principal axes meet
(issue 23, item 3), with the true cameras, on the scenes of bench/probe_focal_calibration.py.

    python bench/measure_smoke_axis.py WORKDIR [--scenes NAME ...]

Per scene (its cached mp4 and ground truth in WORKDIR, made on first use), each way of placing frame 0's axis:
- the axis depth's median relative error over the rows of frame 0's mask, against the density-weighted mean depth
  of the ground truth along the ray through each row's chord centre;
- the share of the initial points (wildsmoke.cameras.points.points_from_views, then fill_points) inside the smoke
  (wildsmoke.cameras.evaluation.evaluate_cameras with the true cameras);
- the smoke's offset from the principal point (wildsmoke.cameras.points.framed's measure).
Prints a markdown table.
"""

import argparse
import sys
from pathlib import Path
from unittest import mock

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import probe_focal_calibration  # noqa: E402
from probe_focal_calibration import SCENES, scene_arrays  # noqa: E402

from wildsmoke.cameras import points as axis  # noqa: E402
from wildsmoke.cameras.evaluation import evaluate_cameras, sample_density  # noqa: E402
from wildsmoke.cameras.model import CameraConfig  # noqa: E402
from wildsmoke.cameras.world import fill_points  # noqa: E402
from wildsmoke.core.geometry import camera_rays_gl  # noqa: E402
from wildsmoke.suite.synthetic import SceneSpec  # noqa: E402

# Plumes the wind carries away from the look-at point (across camera 0's view, along it, dense), two plumes
# side by side, and cameras turning about a point beside the smoke (target_offset, world units): smoke the
# camera keeps less well framed. Seeds 421-434, tuned on by nobody.
DRIFT_SCENES = {
    "drift_across": SceneSpec(seed=421, wind=0.02, wind_angle_deg=0.0, wind_turn_deg=0.0),
    "drift_along": SceneSpec(seed=422, wind=0.02, wind_angle_deg=90.0, wind_turn_deg=0.0),
    "drift_dense": SceneSpec(seed=423, smoke="dense", wind=0.02, wind_turn_deg=30.0),
    "two_plumes": SceneSpec(seed=424, plumes=2),
    "gale_along": SceneSpec(seed=425, wind=0.04, wind_angle_deg=90.0, wind_turn_deg=0.0),
    "gale_across": SceneSpec(seed=426, wind=0.04, wind_angle_deg=0.0, wind_turn_deg=0.0),
    "gale_diagonal": SceneSpec(seed=427, wind=0.04, wind_angle_deg=45.0, wind_turn_deg=0.0),
    "beside_025": SceneSpec(seed=431, target_offset=(0.0, 0.25)),
    "beside_040": SceneSpec(seed=432, target_offset=(0.0, 0.4)),
    "beside_055": SceneSpec(seed=433, target_offset=(0.0, 0.55)),
    "beside_070": SceneSpec(seed=434, target_offset=(0.0, 0.7)),
}
probe_focal_calibration.SCENES.update(DRIFT_SCENES)
RAY_SAMPLES = 600  # depth samples along a chord centre's ray, 0.2 to 3 x the scene centre's depth


def true_axis_depths(
    c2w: np.ndarray, k: np.ndarray, smoke: np.ndarray, density: np.ndarray, gt: dict, depth0: float
) -> np.ndarray:
    """(H,) density-weighted mean depth in front of camera 0 along the ray through each row's chord centre; NaN off the mask."""
    centres, has = axis._chords(smoke)
    out = np.full(smoke.shape[1], np.nan)
    forward = -c2w[0, :3, 2]
    depths = np.linspace(0.2 * depth0, 3.0 * depth0, RAY_SAMPLES)
    for row in np.nonzero(has[0])[0]:
        ray = camera_rays_gl(c2w[0], k[0], np.array([[centres[0, row], row + 0.5]]))[0]
        ray = ray / np.dot(ray, forward)
        values = sample_density(density, gt["grid_lo"], gt["voxel"], c2w[0, :3, 3] + depths[:, None] * ray)
        if values.sum() > 0:
            out[row] = float((depths * values).sum() / values.sum())
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("workdir", type=Path)
    parser.add_argument("--scenes", nargs="+", default=list(SCENES))
    args = parser.parse_args()
    args.workdir.mkdir(parents=True, exist_ok=True)
    config = CameraConfig()
    summary: dict[str, list[tuple[float, float]]] = {}
    print("| scene | offset from the principal point | axis | axis depth error | points inside |")
    print("|---|---|---|---|---|")
    for name in args.scenes:
        _, masks, gt = scene_arrays(args.workdir, name)
        t_n, height, _ = masks.shape
        c2w = gt["c2w"].astype(np.float64)
        k = np.broadcast_to(gt["K"], (t_n, 3, 3)).astype(np.float64)
        smoke = masks > config.mask_threshold
        depth0, how = axis.scene_centre_depth(c2w, config)
        truth = true_axis_depths(c2w, k, smoke, gt["density"][0], gt, depth0)
        centres, has = axis._chords(smoke)
        offset = np.nanmedian(np.where(has, np.abs(centres - k[:, :1, 2]) / smoke.shape[2], np.nan), axis=1)
        views = np.nonzero(smoke.any(axis=(1, 2)))[0]
        views = views[np.unique(np.round(np.linspace(0, len(views) - 1, config.axis_views)).astype(int))]
        ways = {
            "triangulated": axis.axis_depths(c2w, k, smoke, 0, views),
            "principal axes meet": axis.vertical_axis_depths(c2w[0], k[0], height, depth0) if how == axis.AXES_MEET else None,
        }
        for way, rows in ways.items():
            if rows is None:
                print(f"| {name} | | {way} | the principal axes do not meet | |")
                continue
            ok = np.isfinite(truth) & np.isfinite(rows)
            error = float(np.median((rows[ok] - truth[ok]) / truth[ok])) if ok.any() else float("nan")
            with mock.patch.object(axis, "framed", return_value=way != "triangulated"):
                found, notes = axis.points_from_views(c2w, k, smoke, config, world_origin_hint=False)
            pts = fill_points(found, config, notes, "measure")
            inside = evaluate_cameras(c2w, k, pts, c2w, k, gt["density"], gt["grid_lo"], float(gt["voxel"]))["points_inside_frac"]
            summary.setdefault(way, []).append((abs(error), inside))
            print(f"| {name} | {np.median(offset[views]):.3f} | {way} | {error:+.3f} | {inside:.3f} |", flush=True)
    for way, rows in summary.items():
        errors, inside = np.array(rows).T
        print(f"| median ({len(rows)} scenes) | | {way} | {np.median(errors):.3f} (absolute) | {np.median(inside):.3f} |")


if __name__ == "__main__":
    main()
