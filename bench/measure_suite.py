"""The scene suite's extraction figures on the short scenes (bench/suite.yaml), with the mean and the worst.

    python bench/measure_suite.py [--collect-only] [--out bench/results]

Runs the workflow's extraction stages and their evaluation for every suite scene of fewer than
QUARTER_MIN_FRAMES frames (`--keep-going`: a scene whose stage fails is listed with the error
it gave), then writes ``suite_extraction.md`` / ``.json`` naming the commit, the command and the
machine. ``results/suite/extraction.md`` is the workflow's own target over every scene, the
long ones included.
"""

import argparse
import json
import subprocess
import sys
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from wildsmoke.io.provenance import measurement_origin  # noqa: E402
from wildsmoke.suite import QUARTER_MIN_FRAMES, markdown, table  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--collect-only", action="store_true", help="report the metrics already in results/, run nothing")
    parser.add_argument("--out", type=Path, default=REPO / "bench" / "results")
    args = parser.parse_args()
    suite = yaml.safe_load((REPO / "bench" / "suite.yaml").read_text())["suite"]
    short = {name: spec for name, spec in suite.items() if spec["frames"] < QUARTER_MIN_FRAMES}
    targets = [f"results/{name}/extraction_metrics.json" for name in short]
    command = [sys.executable, "-m", "snakemake", "--cores", "2", "--keep-going", *targets,
               "--configfile", "config.yaml", "bench/suite.yaml"]
    if not args.collect_only:
        subprocess.run(command, cwd=REPO)
    scenes, failed = {}, {}
    for name in short:
        path = REPO / "results" / name / "extraction_metrics.json"
        if path.exists():
            scenes[name] = {"extraction": json.loads(path.read_text())["metrics"]}
            continue
        errors = [line for log in sorted((REPO / "logs" / name).glob("*.log")) for line in log.read_text().splitlines()
                  if line.startswith("wildsmoke ") and ": error:" in line]
        failed[name] = errors[0] if errors else "no extraction metrics"
    report = table(scenes, ("extraction",))
    origin = measurement_origin(REPO)
    header = {"commit": origin["commit"], "command": "python bench/measure_suite.py (" + " ".join(command[2:]) + ")",
              "machine": origin["machine"], "date": origin["date"],
              "scenes": f"{len(scenes)} of {len(short)} short scenes measured"}
    text = markdown("Scene suite: extraction (short scenes)", report, short, {}, header)
    if failed:
        text += "\n## Scenes that stopped\n\n" + "".join(f"- {name}: {why}\n" for name, why in failed.items())
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "suite_extraction.md").write_text(text)
    (args.out / "suite_extraction.json").write_text(json.dumps({"header": header, "report": report, "failed": failed,
                                                                  "metrics": scenes}, indent=1, sort_keys=True))
    print(text)


if __name__ == "__main__":
    main()
