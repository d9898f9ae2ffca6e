"""Mask IoU on the scene suite's short scenes with and without the change evidence, over its gain.

    python bench/sweep_masks_change.py [--gains 0 2 3 4 6] [--long] [--jobs 2] [--out bench/results]

Needs each scene's ``results/{scene}/frames.h5`` and ``reference_mask.png`` and the synthetic
``dust3r.npz`` / ``gt.npz`` (``snakemake --cores 2 results/{scene}/reference_mask.png
--configfile config.yaml bench/suite.yaml``). Per scene and gain, ``masks.masks_from_reference``
as the masks stage runs it: propagation and completion, then (gain > 0) the change evidence from
those masks, a second propagation with it and its completion. Mask IoU against
``gt alpha_input > 0.03``, mean over frames and per quarter of the clip. Writes
``suite_masks_change_sweep[_long].md`` naming the commit, the command and the machine.
"""

import argparse
import dataclasses
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from wildsmoke.io.provenance import measurement_origin  # noqa: E402
from wildsmoke.suite.report import QUARTER_MIN_FRAMES  # noqa: E402

GT_ALPHA = 0.03  # evaluate_extraction's gt_alpha_threshold


def scene_ious(name: str, reference_frame: int, gains: list[float]) -> dict[str, dict]:
    """{gain: {"mean": IoU, "quarters": [4 IoUs]}} for one scene, one torch thread."""
    import torch

    torch.set_num_threads(1)
    from wildsmoke.cameras.pointmaps import dust3r_geometry
    from wildsmoke.clean.masks.complete import masks_from_reference
    from wildsmoke.clean.masks.propagate import MaskConfig
    from wildsmoke.core.metrics import frame_ious
    from wildsmoke.io.dust3r import read_dust3r
    from wildsmoke.io.h5 import read_h5
    from wildsmoke.io.png import read_mask_png

    (frames,) = read_h5(REPO / "results" / name / "frames.h5", "frames")
    reference = read_mask_png(REPO / "results" / name / "reference_mask.png")
    dust3r = read_dust3r(REPO / "results" / "synthetic" / name / "dust3r.npz", len(frames))
    geometry = dust3r_geometry(**dust3r, working_size=(frames.shape[2], frames.shape[1]))  # as the geometry stage makes it
    truth = np.load(REPO / "results" / "synthetic" / name / "gt.npz")["alpha_input"].astype(np.float32) > GT_ALPHA
    scores = {}
    for gain in gains:
        config = dataclasses.replace(MaskConfig(), change_gain=gain)
        cameras = (geometry.c2w, geometry.K, geometry.depth)
        masks, _ = masks_from_reference(frames, reference, reference_frame, config, cameras)
        per_frame = frame_ious(masks, truth)
        n = len(per_frame)
        scores[str(gain)] = {
            "mean": float(np.mean(per_frame)),
            "quarters": [float(np.mean(per_frame[q * n // 4 : (q + 1) * n // 4])) for q in range(4)],
        }
    return scores


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--gains", type=float, nargs="+", default=[0.0, 2.0, 3.0, 4.0, 6.0])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--long", action="store_true", help="the long scenes instead of the short ones")
    parser.add_argument("--out", type=Path, default=REPO / "bench" / "results")
    args = parser.parse_args()
    suite = yaml.safe_load((REPO / "bench" / "suite.yaml").read_text())["suite"]
    names = [
        n
        for n, spec in suite.items()
        if (spec["frames"] >= QUARTER_MIN_FRAMES) == args.long and (REPO / "results" / n / "reference_mask.png").exists()
    ]
    with ProcessPoolExecutor(args.jobs) as pool:
        frames = [suite[n].get("reference_frame", 0) for n in names]
        results = dict(zip(names, pool.map(scene_ious, names, frames, [args.gains] * len(names))))
    origin = measurement_origin(REPO)
    keys = [str(g) for g in args.gains]
    lines = [
        f"# Mask IoU with the change evidence, over its gain ({'long' if args.long else 'short'} scenes)",
        "",
        f"- commit: {origin['commit']}",
        f"- command: python bench/sweep_masks_change.py {' '.join(sys.argv[1:])}",
        f"- machine: {origin['machine']}",
        f"- date: {origin['date']}",
        f"- scenes: {len(names)} (those whose reference mask exists; gain 0 = today's propagation + completion)",
        "",
        "| scene | " + " | ".join(f"gain {k}" for k in keys) + " |",
        "|---|" + "---:|" * len(keys),
    ]
    for name, scores in results.items():
        lines.append(f"| {name} | " + " | ".join(f"{scores[k]['mean']:.3f}" for k in keys) + " |")
    for label, reduce in (("mean", np.mean), ("worst", np.min)):
        lines.append(
            f"| **{label}** | " + " | ".join(f"{reduce([s[k]['mean'] for s in results.values()]):.3f}" for k in keys) + " |"
        )
    lines += [
        "",
        "Worst quarter of the clip (mean over scenes of each scene's lowest-quarter IoU):",
        "",
        "| | " + " | ".join(f"gain {k}" for k in keys) + " |",
        "|---|" + "---:|" * len(keys),
        "| worst quarter, mean | "
        + " | ".join(f"{np.mean([min(s[k]['quarters']) for s in results.values()]):.3f}" for k in keys)
        + " |",
        "| worst quarter, worst | "
        + " | ".join(f"{min(min(s[k]['quarters']) for s in results.values()):.3f}" for k in keys)
        + " |",
        "",
    ]
    text = "\n".join(lines)
    args.out.mkdir(parents=True, exist_ok=True)
    stem = "suite_masks_change_sweep" + ("_long" if args.long else "")
    (args.out / f"{stem}.md").write_text(text)
    (args.out / f"{stem}.json").write_text(json.dumps({"origin": origin, "scenes": results}, indent=1, sort_keys=True))
    print(text)


if __name__ == "__main__":
    main()
