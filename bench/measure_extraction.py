"""Measure the extraction, camera and view stages against ground truth, and the workflow's wall times.

    python bench/measure_extraction.py [--scenes toy dev_light dev_dense] [--out bench/results]

Runs the real workflow on the synthetic scenes of ../shared/data (a scene config per scene,
`smoke: auto` so the decision is measured too) in a scratch working directory, then:
- the time of a first run of the toy scene's `results/toy/smoke.h5` from nothing, and of a
  rerun with nothing changed;
- each scene's extraction, camera and view metrics (DUSt3R cameras), with per-stage times;
- each scene's builtin cameras (the same scene without its dust3r.npz, scene `bench_<name>_builtin`:
  the cameras and points from the frames and the workflow's own masks);
- the real FoSp pair: the first frame's mask propagated to the second, IoU against its mask.
Writes a JSON and a Markdown table.
"""

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared" / "data"
SHIPPED = ["Snakefile", "rules", "scripts", "schemas", "profiles", "wildsmoke", "config.yaml", "data/toy"]
STAGES = [
    "ingest",
    "annotate",
    "masks",
    "dehaze",
    "extract",
    "evaluate_extraction",
    "cameras",
    "views",
    "evaluate_cameras",
    "evaluate_views",
]


def copy_checkout(workdir: Path) -> None:
    """A fresh copy of what ships (SHIPPED) at ``workdir``, so a run reuses no earlier result."""
    shutil.rmtree(workdir, ignore_errors=True)
    for name in SHIPPED:
        source, target = REPO / name, workdir / name
        target.parent.mkdir(parents=True, exist_ok=True)
        (shutil.copytree if source.is_dir() else shutil.copy2)(source, target)


def snakemake(workdir: Path, *args: str) -> float:
    start = time.perf_counter()
    env = dict(os.environ, PYTHONPATH=str(workdir))
    result = subprocess.run(
        [sys.executable, "-m", "snakemake", "--cores", "2", *args], cwd=workdir, env=env, capture_output=True, text=True
    )
    if result.returncode != 0:
        raise RuntimeError(result.stdout[-2000:] + result.stderr[-4000:])
    return time.perf_counter() - start


def scene_entry(name: str, dust3r: bool = True) -> dict:
    info = yaml.safe_load((SHARED / name / "scene.yaml").read_text())
    entry = {
        "video": str(SHARED / name / "video.mp4"),
        "reference_mask": str(SHARED / name / "reference_mask.png"),
        "smoke": "auto",
        "frames": {"total": info["frames"], "train": info["train_frames"]},
        "gt": str(SHARED / name / "gt.npz"),
    }
    if dust3r:
        entry["dust3r"] = str(SHARED / name / "dust3r.npz")
    return entry


def stage_seconds(workdir: Path, scene: str, stages: list[str] = STAGES) -> dict:
    """Wall seconds of each stage for ``scene``, from the time its log ends with (stages without one are left out)."""
    from wildsmoke.io.runlog import logged_usage

    times = {}
    for stage in stages:
        usage = logged_usage(workdir / "logs" / scene / f"{stage}.log")
        if usage is not None:
            times[stage] = usage["s"]
    return times


def fosp_iou() -> dict:
    """The real pair: propagate the first frame's mask to the second (frames 60 s apart)."""
    from wildsmoke.clean.masks.propagate import MaskConfig, propagate_masks
    from wildsmoke.core.metrics import iou
    from wildsmoke.io.png import read_mask_png

    images = sorted((SHARED / "fosp_smokeseg" / "JPEGImages").glob("*.jpg"))
    labels = sorted((SHARED / "fosp_smokeseg" / "SegmentationClass").glob("*.png"))
    frames = np.stack([cv2.imread(str(p))[..., ::-1] for p in images]).astype(np.float32) / 255.0
    truth = [read_mask_png(p) for p in labels]
    start = time.perf_counter()
    masks = propagate_masks(frames, truth[0], 0, MaskConfig())
    return {
        "iou_propagated": iou(masks[1], truth[1]),
        "iou_copy_first_mask": iou(truth[0], truth[1]),
        "seconds": time.perf_counter() - start,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", nargs="+", default=["toy", "dev_light", "dev_dense"])
    parser.add_argument("--out", type=Path, default=REPO / "bench" / "results")
    parser.add_argument("--workdir", type=Path, default=Path("/tmp/wildsmoke-bench"))
    args = parser.parse_args()

    copy_checkout(args.workdir)
    report = {"machine": f"{os.cpu_count()} cores", "toy_first_run_s": snakemake(args.workdir, "results/toy/smoke.h5")}
    report["toy_rerun_nothing_changed_s"] = snakemake(args.workdir, "results/toy/smoke.h5")

    config = {
        "scenes": {f"bench_{name}": scene_entry(name) for name in args.scenes}
        | {f"bench_{name}_builtin": scene_entry(name, dust3r=False) for name in args.scenes}
    }
    (args.workdir / "bench.yaml").write_text(yaml.safe_dump(config))
    report["scenes"] = {}
    for name in args.scenes:
        scene = f"bench_{name}"
        targets = [f"results/{scene}/{kind}_metrics.json" for kind in ("extraction", "camera", "view")]
        seconds = snakemake(args.workdir, *targets, "--configfile", "config.yaml", "bench.yaml")
        metrics = json.loads((args.workdir / targets[0]).read_text())["metrics"]
        report["scenes"][name] = {
            "metrics": metrics,
            "wall_s": seconds,
            "stage_s": stage_seconds(args.workdir, scene),
            "cameras": json.loads((args.workdir / targets[1]).read_text())["metrics"],
            "views": json.loads((args.workdir / targets[2]).read_text())["metrics"],
        }
        print(name, json.dumps(report["scenes"][name], indent=1), flush=True)
        target = f"results/{scene}_builtin/camera_metrics.json"
        seconds = snakemake(args.workdir, target, "--configfile", "config.yaml", "bench.yaml")
        report["scenes"][name]["builtin_cameras"] = json.loads((args.workdir / target).read_text())["metrics"]
        report["scenes"][name]["builtin_cameras"]["wall_s"] = seconds
        print(name, "builtin", json.dumps(report["scenes"][name]["builtin_cameras"], indent=1), flush=True)
    sys.path.insert(0, str(REPO))
    report["fosp"] = fosp_iou()

    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "extraction.json").write_text(json.dumps(report, indent=2))
    rows = [
        "| scene | smoke type | mask IoU | opacity PSNR | smoke PSNR | background PSNR in smoke | wall s |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, entry in report["scenes"].items():
        m = entry["metrics"]
        rows.append(
            f"| {name} | {m['smoke_type']} | {m['mask_iou']:.3f} | {m['opacity_psnr']:.2f} | {m['smoke_psnr']:.2f} | "
            f"{m.get('background_psnr_in_smoke', float('nan')):.2f} | {entry['wall_s']:.0f} |"
        )
    rows.append("")
    rows.append(
        f"toy first run {report['toy_first_run_s']:.1f} s, rerun {report['toy_rerun_nothing_changed_s']:.1f} s; "
        f"FoSp IoU {report['fosp']['iou_propagated']:.3f} (copy {report['fosp']['iou_copy_first_mask']:.3f})"
    )
    rows += [
        "",
        "| scene | cameras | relative rotation median deg | focal error | centre error max / path | "
        "points inside (centre alignment) | points inside (pose alignment) |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, entry in report["scenes"].items():
        for c in (entry["cameras"], entry["builtin_cameras"]):
            rows.append(
                f"| {name} | {c['backend']} | {c['rel_rot_err_median_deg']:.2f} | {c['focal_err_rel']:.3f} | "
                f"{c['centre_err_max_rel']:.4f} | {c['points_inside_frac']:.3f} | {c['points_inside_frac_pose_aligned']:.3f} |"
            )
    (args.out / "extraction.md").write_text("\n".join(rows) + "\n")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
