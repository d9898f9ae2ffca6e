"""The asset end to end: toy from scratch (timed), then the development scenes; stage times and metrics.

    python bench/measure_asset.py [--scenes toy dev_light dev_dense] [--out bench/results]

Runs the real workflow (default settings) in a fresh copy of the checkout, so nothing is
reused from earlier runs: `snakemake --cores 2 results/{scene}/metrics.json`. Writes
bench/results/asset.{json,md}: per-stage seconds (the time each stage's log ends with), wall time, and the
evaluate stage's metrics (PSNR / SSIM, all-black PSNR for scale).
"""

import argparse
import json
import os
import sys
import time
from pathlib import Path

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
from measure_extraction import REPO, copy_checkout, scene_entry, snakemake, stage_seconds  # noqa: E402

STAGES = ["ingest", "annotate", "masks", "dehaze", "extract", "cameras", "views", "physical", "visual", "asset", "evaluate"]
COLUMNS = ["reconstruction", "novel_view", "future_input_view", "future_novel_view"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", nargs="+", default=["toy", "dev_light", "dev_dense"])
    parser.add_argument("--out", type=Path, default=REPO / "bench" / "results")
    parser.add_argument("--workdir", type=Path, default=Path("/tmp/wildsmoke-asset-bench"))
    parser.add_argument(
        "--keep-others",
        action="store_true",
        help="keep the other scenes' entries of the existing OUT/asset.json (each entry says when it was run)",
    )
    args = parser.parse_args()

    copy_checkout(args.workdir)
    config = {"scenes": {name: scene_entry(name) for name in args.scenes if name != "toy"}}
    (args.workdir / "bench.yaml").write_text(yaml.safe_dump(config))
    report = {"machine": f"{os.cpu_count()} cores", "scenes": {}}
    for name in args.scenes:
        target = f"results/{name}/metrics.json"
        extra = [] if name == "toy" else ["--configfile", "config.yaml", "bench.yaml"]
        load_start = os.getloadavg()
        seconds = snakemake(args.workdir, target, *extra)
        metrics = json.loads((args.workdir / target).read_text())["metrics"]
        report["scenes"][name] = {
            "run": time.strftime("%Y-%m-%d %H:%M"),
            "wall_s": seconds,
            "stage_s": stage_seconds(args.workdir, name, STAGES),
            "metrics": metrics,
            "load_average_start": load_start,
            "load_average_end": os.getloadavg(),
        }
        print(name, json.dumps(report["scenes"][name], indent=1), flush=True)
    if args.keep_others and (args.out / "asset.json").exists():
        earlier = json.loads((args.out / "asset.json").read_text())
        report["scenes"] = {**earlier["scenes"], **report["scenes"]}
    write_report(report, args.out)


def write_report(report: dict, out: Path) -> None:
    """``out/asset.json`` and ``out/asset.md`` (metrics, stage seconds, when and under what load) of ``report``."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "asset.json").write_text(json.dumps(report, indent=2))
    rows = [
        "| scene | " + " | ".join(f"{c} PSNR / SSIM (black)" for c in COLUMNS) + " | wall s |",
        "|---" * (len(COLUMNS) + 2) + "|",
    ]
    for name, entry in report["scenes"].items():
        m = entry["metrics"]
        cells = [f"{m[c]['psnr']:.2f} / {m[c]['ssim']:.3f} ({m[c]['black_psnr']:.1f})" for c in COLUMNS]
        rows.append(f"| {name} | " + " | ".join(cells) + f" | {entry['wall_s']:.0f} |")
    rows += ["", "| scene | " + " | ".join(STAGES) + " |", "|---" * (len(STAGES) + 1) + "|"]
    for name, entry in report["scenes"].items():
        rows.append(f"| {name} | " + " | ".join(f"{entry['stage_s'].get(s, float('nan')):.0f}" for s in STAGES) + " |")
    rows += [""] + [
        f"{name}: run {entry.get('run', '?')}, load average (1, 5, 15 min) at start "
        f"{entry.get('load_average_start')}, at end {entry.get('load_average_end')}"
        for name, entry in report["scenes"].items()
    ]
    (out / "asset.md").write_text("\n".join(rows) + "\n")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
