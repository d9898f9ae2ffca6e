"""Time one position-based-fluid step (wildsmoke.particles.pbf) on 2,000 particles at rest density.

    python bench/measure_pbf.py [--out bench/results] [--runs 5] [--threads 1]

A seeded Gaussian cloud scaled to the mean rest density (``world_scale``), one step compiled
first, then ``--runs`` steps timed; taichi on ``--threads`` threads. Writes pbf.md naming the
commit, command and machine. (This was a test that only printed; a timing is a measurement.)
"""

import argparse
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from wildsmoke.core.taichi_runtime import init  # noqa: E402
from wildsmoke.io.provenance import measurement_origin  # noqa: E402
from wildsmoke.particles.pbf.neighbours import neighbours  # noqa: E402
from wildsmoke.particles.pbf.solver import PBFConfig, step, world_scale  # noqa: E402

PARTICLES = 2000
DT_FRAMES = 5.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=REPO / "bench" / "results")
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    init(args.threads)
    config = PBFConfig()
    cloud = np.random.default_rng(10).normal(size=(PARTICLES, 3)).astype(np.float32)
    x = (cloud * world_scale(cloud, config)).astype(np.float32)
    v = np.zeros_like(x)
    x, v = step(x, v, DT_FRAMES, config)  # compiles the kernels
    start = time.perf_counter()
    for _ in range(args.runs):
        x, v = step(x, v, DT_FRAMES, config)
    per_step_ms = 1e3 * (time.perf_counter() - start) / max(args.runs, 1)
    counts = (neighbours(x, config.kernel_radius, config.max_neighbours) >= 0).sum(1)
    origin = measurement_origin(REPO)
    text = (
        "\n".join(
            [
                "# One PBF step, 2,000 particles",
                "",
                f"- commit: {origin['commit']}",
                f"- command: python bench/measure_pbf.py --runs {args.runs} --threads {args.threads}",
                f"- machine: {origin['machine']}",
                f"- date: {origin['date']}",
                "",
                f"{per_step_ms:.1f} ms a step, {counts.mean():.0f} neighbours a particle on average "
                f"({args.runs} steps after one to compile).",
            ]
        )
        + "\n"
    )
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "pbf.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
