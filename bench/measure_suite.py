"""The scene suite's figures on the short scenes (bench/suite.yaml), with the mean and the worst.

    python bench/measure_suite.py [--stages extraction [asset]] [--collect-only] [--out bench/results]

Runs the workflow's stages and their evaluation for every suite scene of fewer than
QUARTER_MIN_FRAMES frames (`--keep-going`: a scene whose stage fails is listed with the error
it gave), then writes ``suite_extraction.md`` / ``.json`` (``suite_asset.md`` with the asset:
the reconstruction and its views) naming the commit, the command and the machine.
``results/suite/extraction.md`` is the workflow's own target over every scene, the long ones
included.
"""

import argparse
import json
import subprocess
import sys
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from wildsmoke.config import SUITE_STAGE_FILES  # noqa: E402
from wildsmoke.io.provenance import measurement_origin  # noqa: E402
from wildsmoke.suite.report import QUARTER_MIN_FRAMES, markdown, table  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--collect-only", action="store_true", help="report the metrics already in results/, run nothing")
    parser.add_argument("--stages", nargs="+", choices=["extraction", "asset"], default=["extraction"])
    parser.add_argument("--out", type=Path, default=REPO / "bench" / "results")
    args = parser.parse_args()
    stages = tuple(args.stages)
    suite = yaml.safe_load((REPO / "bench" / "suite.yaml").read_text())["suite"]
    short = {name: spec for name, spec in suite.items() if spec["frames"] < QUARTER_MIN_FRAMES}
    targets = [f"results/{name}/{SUITE_STAGE_FILES[stage]}" for name in short for stage in stages]
    command = [
        sys.executable,
        "-m",
        "snakemake",
        "--cores",
        "2",
        "--keep-going",
        *targets,
        "--configfile",
        "config.yaml",
        "bench/suite.yaml",
    ]
    if not args.collect_only:
        subprocess.run(command, cwd=REPO)
    scenes, failed = {}, {}
    for name in short:
        paths = {stage: REPO / "results" / name / SUITE_STAGE_FILES[stage] for stage in stages}
        if all(path.exists() for path in paths.values()):
            scenes[name] = {stage: json.loads(path.read_text())["metrics"] for stage, path in paths.items()}
            continue
        errors = [
            line
            for log in sorted((REPO / "logs" / name).glob("*.log"))
            for line in log.read_text().splitlines()
            if line.startswith("wildsmoke ") and ": error:" in line
        ]
        failed[name] = errors[0] if errors else "no metrics of " + ", ".join(s for s, p in paths.items() if not p.exists())
    report = table(scenes, stages)
    stem = "suite_asset" if "asset" in stages else "suite_extraction"
    origin = measurement_origin(REPO)
    header = {
        "commit": origin["commit"],
        "command": "python bench/measure_suite.py (" + " ".join(command[2:]) + ")",
        "machine": origin["machine"],
        "date": origin["date"],
        "scenes": f"{len(scenes)} of {len(short)} short scenes measured",
    }
    text = markdown(f"Scene suite: {', '.join(stages)} (short scenes)", report, short, {}, header)
    if failed:
        text += "\n## Scenes that stopped\n\n" + "".join(f"- {name}: {why}\n" for name, why in failed.items())
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / f"{stem}.md").write_text(text)
    (args.out / f"{stem}.json").write_text(
        json.dumps({"header": header, "report": report, "failed": failed, "metrics": scenes}, indent=1, sort_keys=True)
    )
    print(text)


if __name__ == "__main__":
    main()
