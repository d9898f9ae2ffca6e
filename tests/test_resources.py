"""What each job asks an executor for: grows with the clip, more on a retry, never below the floors."""

import pytest

from wildsmoke.resources import (
    MEMORY_FLOOR_MB,
    REFERENCE_FRAMES,
    REFERENCE_SIDE_PX,
    RUNTIME_FLOOR_MIN,
    STAGE_COSTS,
    job_resources,
)


@pytest.mark.parametrize("stage", [*STAGE_COSTS, "simulate", "blender"])
def test_requests_grow_with_frames_side_and_attempt_and_respect_the_floors(stage):
    small = job_resources(stage, REFERENCE_FRAMES, REFERENCE_SIDE_PX)
    long = job_resources(stage, 4 * REFERENCE_FRAMES, REFERENCE_SIDE_PX)
    wide = job_resources(stage, REFERENCE_FRAMES, 4 * REFERENCE_SIDE_PX)
    retry = job_resources(stage, REFERENCE_FRAMES, REFERENCE_SIDE_PX, attempt=2)
    for request in (small, long, wide, retry):
        assert request["mem_mb"] >= MEMORY_FLOOR_MB and request["runtime"] >= RUNTIME_FLOOR_MIN
        assert all(isinstance(v, int) for v in request.values())
    for key in ("mem_mb", "runtime"):
        assert long[key] >= small[key] and wide[key] >= small[key] and retry[key] >= small[key]


def test_a_real_clip_asks_for_more_than_the_reference_and_the_visual_stage_most_time():
    clip = {stage: job_resources(stage, 270, 512) for stage in STAGE_COSTS}
    assert clip["visual"]["runtime"] == max(r["runtime"] for r in clip.values())
    assert clip["visual"]["runtime"] > job_resources("visual", REFERENCE_FRAMES, REFERENCE_SIDE_PX)["runtime"]
    assert clip["dehaze"]["mem_mb"] > MEMORY_FLOOR_MB


@pytest.mark.parametrize("frames, side, attempt", [(0, 0, 0), (-5, 1, -1)])
def test_degenerate_sizes_give_the_floors_not_errors(frames, side, attempt):
    request = job_resources("masks", frames, side, attempt)
    assert request == {"mem_mb": MEMORY_FLOOR_MB, "runtime": RUNTIME_FLOOR_MIN}
