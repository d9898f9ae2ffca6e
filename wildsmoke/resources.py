"""What a job of each stage asks an executor for (SLURM, Kubernetes, a cloud batch), from the cost measurements.

Time and peak memory of a stage at REFERENCE_FRAMES frames and REFERENCE_SIDE_PX px on the long
side, and their power laws in frames and long side, are those of ``bench/results/cost_scaling.md``
(2 cores, AMD EPYC, no GPU: ``snakemake results/scaling/scaling.md``). A job asks for
MEMORY_HEADROOM times the predicted peak and RUNTIME_HEADROOM times the predicted time, both
times the attempt (``--retries`` asks for more after a job is killed), never less than the floors.
The long side is the video's, capped at ``ingest.max_size`` (the working size).
"""

from __future__ import annotations

import math
from typing import NamedTuple

REFERENCE_FRAMES, REFERENCE_SIDE_PX = 64, 128
MEMORY_HEADROOM = 2.0  # asked / predicted peak memory: the fits' scatter, another clip's content
RUNTIME_HEADROOM = 3.0  # asked / predicted wall time: a slower or busier node
MEMORY_FLOOR_MB = 1000  # python, torch and taichi alone take about 300 MiB
RUNTIME_FLOOR_MIN = 10


class StageCost(NamedTuple):
    """A stage's wall time (s) and peak memory (MiB) at the reference size and their exponents: cost ~ frames^p side^q."""

    seconds: float
    time_p_frames: float
    time_p_side: float
    mib: float
    memory_p_frames: float
    memory_p_side: float


STAGE_COSTS = {  # bench/results/cost_scaling.md; negative exponents (noise) as 0
    "ingest": StageCost(2.2, 0.49, 0.79, 311, 0.24, 0.78),
    "annotate": StageCost(1.9, 0.50, 0.43, 282, 0.14, 0.51),
    "geometry": StageCost(2.5, 0.66, 1.13, 294, 0.19, 0.61),
    "masks": StageCost(25.6, 0.97, 1.46, 472, 0.32, 1.05),
    "cameras": StageCost(2.5, 0.72, 1.40, 321, 0.23, 0.71),  # DUSt3R's or calibrated cameras, imported
    # a scene without dust3r.npz: COLMAP's mappings and the plane sweep, bench/results/builtin_cameras_cost.md (the
    # time and memory of the development scenes' stage logs, two mapping processes' memory on top, the exponents of one
    # clip at four sizes; bench/results/colmap_processes.md)
    "cameras_builtin": StageCost(190.0, 0.51, 0.21, 1330, 0.25, 0.16),
    "dehaze": StageCost(228.1, 0.32, 0.94, 888, 0.25, 0.83),
    "extract": StageCost(3.1, 0.60, 1.04, 331, 0.35, 1.01),
    "views": StageCost(5.1, 0.92, 1.65, 342, 0.30, 1.00),
    "physical": StageCost(68.6, 1.04, 1.44, 548, 0.25, 0.98),
    "visual": StageCost(199.4, 0.61, 1.65, 554, 0.29, 1.01),
    "asset": StageCost(22.2, 0.88, 0.19, 566, 0.88, 0.09),
    "export": StageCost(6.8, 0.70, 0.18, 381, 0.79, 0.05),
    "evaluate": StageCost(8.4, 0.00, 1.05, 481, 0.43, 1.16),
    # the view prior's stages work on no clip (exponents 0); their default settings' cost,
    # bench/results/view_prior.md (it grows with prior.plumes and prior_model.steps)
    "prior_data": StageCost(588.0, 0.0, 0.0, 2236, 0.0, 0.0),
    "prior_model": StageCost(387.0, 0.0, 0.0, 3343, 0.0, 0.0),
}
OTHER_STAGE = StageCost(60.0, 1.0, 1.0, 500, 0.5, 1.0)  # not in the scaling runs (simulate, blender, reports): a guess
GPU_STAGES = ("dehaze", "physical", "visual", "simulate")  # stages that run on CUDA when a job is given one


def job_resources(stage: str, frames: int, long_side_px: int, attempt: int = 1) -> dict[str, int]:
    """``{"mem_mb": MB, "runtime": minutes}`` a job of ``stage`` asks for on a clip of ``frames`` frames (>= 1)
    and ``long_side_px`` px (>= 1), attempt ``attempt`` (>= 1)."""
    cost = STAGE_COSTS.get(stage, OTHER_STAGE)
    frame_ratio = max(frames, 1) / REFERENCE_FRAMES
    side_ratio = max(long_side_px, 1) / REFERENCE_SIDE_PX
    seconds = cost.seconds * frame_ratio**cost.time_p_frames * side_ratio**cost.time_p_side
    mib = cost.mib * frame_ratio**cost.memory_p_frames * side_ratio**cost.memory_p_side
    attempt = max(attempt, 1)
    return {
        "mem_mb": max(MEMORY_FLOOR_MB, math.ceil(MEMORY_HEADROOM * mib * 1.048576 * attempt)),  # MiB -> MB
        "runtime": max(RUNTIME_FLOOR_MIN, math.ceil(RUNTIME_HEADROOM * seconds / 60.0 * attempt)),
    }
