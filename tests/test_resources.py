"""What each job asks an executor for: grows with the clip, more on a retry, never below the floors."""

import re

import pytest
import yaml

from tests.test_workflow import checkout, snakemake
from wildsmoke.resources import (
    MEMORY_FLOOR_MB,
    REFERENCE_FRAMES,
    REFERENCE_SIDE_PX,
    RUNTIME_FLOOR_MIN,
    STAGE_COSTS,
    job_resources,
)

# A cameras job as Snakemake prints it: its scene and its resources line.
CAMERAS_JOB = re.compile(r"^rule cameras:\n(?:    .*\n)*?    wildcards: scene=(\w+)\n(?:    .*\n)*?    resources: (.*)$", re.M)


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


def test_a_scene_without_dust3r_asks_for_the_built_in_cameras_cost(tmp_path):
    """The cameras job of a scene with no dust3r.npz (COLMAP's mappings: about 1 GiB and minutes) asks for
    cameras_builtin's resources, the DUSt3R import for cameras'; the dry run prints what each job declares."""
    root = checkout(tmp_path / "repo")
    toy = yaml.safe_load((root / "config.yaml").read_text())["scenes"]["toy"]
    extra = root / "builtin.yaml"
    extra.write_text(yaml.safe_dump({"scenes": {"toy_builtin": {k: v for k, v in toy.items() if k != "dust3r"}}}))
    targets = ("results/toy/cameras.h5", "results/toy_builtin/cameras.h5")
    output = snakemake(root, "-n", *targets, configs=("config.yaml", str(extra)))
    asked = {scene: dict(re.findall(r"(\w+)=([^,]+)", resources)) for scene, resources in CAMERAS_JOB.findall(output)}
    frames, side = toy["frames"]["total"], 96  # the toy video's long side
    for scene, stage in (("toy", "cameras"), ("toy_builtin", "cameras_builtin")):
        expected = job_resources(stage, frames, side)
        assert (int(asked[scene]["mem_mb"]), int(asked[scene]["runtime"])) == (expected["mem_mb"], expected["runtime"]), scene
    assert asked["toy_builtin"]["mem_mb"] != asked["toy"]["mem_mb"]
