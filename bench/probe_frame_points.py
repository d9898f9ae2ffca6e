"""Probe: each frame's own smoke points for the built-in path (issue 23, item 3).

    python bench/probe_frame_points.py WORKDIR [--layers -1 -0.5 0] [--scenes NAME ...]

The views stage takes each frame's depth proxy from that frame's own smoke points where the
camera backend gives them (DUSt3R's surface points), else from frame 0's initial points, which
the plume moves away from. On the scenes of bench/probe_focal_calibration.py (seeds 401-408,
cached in WORKDIR), with the ground-truth cameras and masks (GT opacity > REFERENCE_ALPHA), the
depth proxy (wildsmoke.views.lift._depth_proxy) of each frame is compared with the depth of the
ground-truth smoke surface (where a ray's opacity reaches half its total; what the synthetic
dust3r.npz holds) at the pixels whose opacity is above SURFACE_ALPHA, from:
initial (frame 0's points only), surface (400 ground-truth surface points of the frame: the DUSt3R
path), and own (wildsmoke.cameras.points.frame_points_from_views, its FRAME_POINT_LAYERS set to
each of --layers). Figures: median relative depth error over all frames and such pixels.
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent
sys.path.insert(0, str(REPO.parent))
sys.path.insert(0, str(REPO))

from probe_focal_calibration import SCENES, scene_arrays  # noqa: E402

import wildsmoke.cameras.points as points_module  # noqa: E402
from wildsmoke.cameras.model import CameraConfig  # noqa: E402
from wildsmoke.cameras.points import frame_points_from_views, points_from_views  # noqa: E402
from wildsmoke.suite.synthetic import SIGMA_SCALE, surface_points  # noqa: E402
from wildsmoke.views.lift import MIN_FRAME_POINTS, _depth_proxy  # noqa: E402
from wildsmoke.views.schedule import ViewsConfig  # noqa: E402

GT_SURFACE_POINTS = 400  # as CameraConfig.frame_points


def median_error(frames: list[tuple[np.ndarray, float]], centre, c2w, k, truth, seen) -> float:
    """Median |proxy - truth| / truth over the seen pixels of every frame; frames: per frame (points (P,3), radius)."""
    out = []
    height, width = truth.shape[1:]
    for t, (pts, radius) in enumerate(frames):
        if seen[t].any():
            proxy = _depth_proxy(pts, c2w[t], k[t], height, width, centre, radius, ViewsConfig())
            out.append(np.abs(proxy[seen[t]] - truth[t][seen[t]]) / truth[t][seen[t]])
    return float(np.median(np.concatenate(out)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("workdir", type=Path)
    parser.add_argument("--layers", nargs="+", type=float, default=[-1.0, -0.5, 0.0])
    parser.add_argument("--scenes", nargs="+", default=list(SCENES))
    args = parser.parse_args()
    rows = {}
    views = ViewsConfig()
    print("| scene | initial | surface (DUSt3R) | " + " | ".join(f"own, layer {f}" for f in args.layers) + " |")
    print("|---" * (3 + len(args.layers)) + "|")
    for name in args.scenes:
        _, masks, gt = scene_arrays(args.workdir, name)
        spec = SCENES[name]
        t_n, size = len(masks), masks.shape[1]
        c2w, k = gt["c2w"], np.broadcast_to(gt["K"], (t_n, 3, 3))
        smoke = masks > 0.5
        truth = np.full((t_n, size, size), np.nan)
        surface = []
        rng = np.random.default_rng(0)
        for t in range(t_n):
            pts = surface_points(gt["density"][t], SIGMA_SCALE[spec.smoke], c2w[t], k[t], size, gt["alpha_input"][t])
            ok = np.all(np.isfinite(pts), axis=-1)
            truth[t][ok] = (pts[ok] - c2w[t, :3, 3]) @ -c2w[t, :3, 2]
            flat = pts[ok]
            surface.append(flat[rng.choice(len(flat), min(len(flat), GT_SURFACE_POINTS), replace=False)])
        seen = np.isfinite(truth)
        initial, _ = points_from_views(c2w, k, smoke, CameraConfig(), world_origin_hint=False)
        centre = initial.mean(axis=0)
        initial_frames = [(initial, views.initial_depth_radius)] * t_n
        row = {
            "initial": median_error(initial_frames, centre, c2w, k, truth, seen),
            "surface": median_error([(p, views.depth_radius) for p in surface], centre, c2w, k, truth, seen),
        }
        for f in args.layers:
            points_module.FRAME_POINT_LAYERS = (f,)
            own = frame_points_from_views(initial, c2w, k, smoke, CameraConfig())
            frames = [(p, views.depth_radius) if len(p) >= MIN_FRAME_POINTS else initial_frames[0] for p in own]
            row[f"own, layer {f}"] = median_error(frames, centre, c2w, k, truth, seen)
        rows[name] = row
        print(f"| {name} | " + " | ".join(f"{v:.3f}" for v in row.values()) + " |", flush=True)
    print("| median | " + " | ".join(f"{np.median([r[key] for r in rows.values()]):.3f}" for key in row) + " |")
    (args.workdir / "frame_points.json").write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
