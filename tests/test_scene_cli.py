"""``wildsmoke new`` writes a scene file the workflow accepts; ``wildsmoke status`` reads Snakemake's summary."""

import base64
import re

import pytest
import yaml

from tests.conftest import REPO, write_video
from wildsmoke.cli import main, running_outputs, stage_status
from wildsmoke.config import check_scenes, schema_errors


@pytest.fixture
def in_tmp(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_new_writes_a_valid_scene_and_prints_the_command(in_tmp, clip, capsys):
    write_video(in_tmp / "clip.mp4", clip)
    assert main(["new", "city", "clip.mp4", "--box", "4", "6", "30", "28", "--smoke", "light"]) == 0
    printed = capsys.readouterr().out
    assert "snakemake --cores 2 results/city/asset.h5 --configfile scenes/city.yaml" in printed
    config = yaml.safe_load((in_tmp / "scenes" / "city.yaml").read_text())
    scene = config["scenes"]["city"]
    assert scene == {"video": "clip.mp4", "smoke": "light", "frames": {"total": 8, "train": 7}, "box": [4.0, 6.0, 30.0, 28.0]}
    schema_errors(config, REPO / "schemas" / "config.schema.yaml")  # raises on an invalid scene
    check_scenes(config)


def test_new_with_a_mask_and_dust3r_keeps_their_paths(in_tmp, clip):
    write_video(in_tmp / "clip.mp4", clip)
    (in_tmp / "mask.png").write_bytes(b"")  # the path is kept as given; its content is checked by the workflow
    (in_tmp / "dust3r.npz").write_bytes(b"")
    assert main(["new", "c2", "clip.mp4", "--mask", "mask.png", "--dust3r", "dust3r.npz", "--frames", "6"]) == 0
    scene = yaml.safe_load((in_tmp / "scenes" / "c2.yaml").read_text())["scenes"]["c2"]
    assert scene["reference_mask"] == "mask.png" and scene["dust3r"] == "dust3r.npz"
    assert scene["frames"] == {"total": 6, "train": 5} and scene["smoke"] == "auto"


@pytest.mark.parametrize(
    "arguments, message",
    [
        (["--box", "60", "0", "90", "10"], "--box = \\[60, 0, 90, 10\\]: lies outside the video's 48x32 frame"),
        (["--box", "1", "1", "9", "9", "--frames", "20"], "holds 8 frames; --frames 20: expected 2 to 8"),
        (["--box", "1", "1", "9", "9", "--train", "9"], "frames.train = 9: expected at most frames.total = 8"),
    ],
)
def test_new_refuses_a_bad_scene_in_one_line_and_writes_nothing(in_tmp, clip, capsys, arguments, message):
    write_video(in_tmp / "clip.mp4", clip)
    assert main(["new", "city", "clip.mp4", *arguments]) == 1
    error = capsys.readouterr().err
    assert error.startswith("wildsmoke: error: ") and len(error.strip().splitlines()) == 1
    assert re.search(message, error), error
    assert not (in_tmp / "scenes" / "city.yaml").exists()


def test_new_keeps_an_existing_scene_file_unless_forced(in_tmp, clip, capsys):
    write_video(in_tmp / "clip.mp4", clip)
    assert main(["new", "city", "clip.mp4", "--box", "4", "6", "30", "28"]) == 0
    assert main(["new", "city", "clip.mp4", "--box", "1", "1", "9", "9"]) == 1
    assert "exists; pass --force" in capsys.readouterr().err
    assert main(["new", "city", "clip.mp4", "--box", "1", "1", "9", "9", "--force"]) == 0
    assert yaml.safe_load((in_tmp / "scenes" / "city.yaml").read_text())["scenes"]["city"]["box"] == [1, 1, 9, 9]


def test_new_refuses_the_name_of_a_scene_config_yaml_has(in_tmp, clip, capsys):
    write_video(in_tmp / "clip.mp4", clip)
    (in_tmp / "config.yaml").write_text((REPO / "config.yaml").read_text())  # the workflow's, with scene toy
    assert main(["new", "toy", "clip.mp4", "--box", "4", "6", "30", "28"]) == 1
    assert "scene 'toy' is in" in capsys.readouterr().err and not (in_tmp / "scenes").exists()


def test_new_counts_the_frames_a_video_really_has(in_tmp, clip):
    write_video(in_tmp / "clip.mp4", clip)
    assert main(["new", "city", "clip.mp4", "--box", "4", "6", "30", "28"]) == 0
    assert yaml.safe_load((in_tmp / "scenes" / "city.yaml").read_text())["scenes"]["city"]["frames"]["total"] == len(clip)


def test_new_names_a_missing_video(in_tmp, capsys):
    assert main(["new", "city", "nowhere.mp4", "--box", "1", "1", "9", "9"]) == 1
    assert "nowhere.mp4: no such video file or frame folder" in capsys.readouterr().err


SUMMARY = "\n".join(
    [
        "Building DAG of jobs...",
        "output_file\tdate\trule\tlog-file(s)\tstatus\tplan",
        "results/c/frames.h5\tTue\tingest\tlogs/c/ingest.log\tok\tno update",
        "results/c/frames.png\tTue\tingest\tlogs/c/ingest.log\tok\tno update",
        "results/c/masks.h5\tTue\tmasks\tlogs/c/masks.log\tok\tupdate pending",
        "results/c/masks.png\tTue\tmasks\tlogs/c/masks.log\tok\tno update",
        "results/c/smoke.h5\t-\textract\tlogs/c/extract.log\tmissing\tupdate pending",
        "results/c/asset.h5\tTue\tasset\tlogs/c/asset.log\tset of input files has changed since last execution\tupdate pending",
        "results/c/visual.h5\t-\tvisual\tlogs/c/visual.log\tmissing\tupdate pending",
    ]
)


def test_status_is_the_worst_state_of_a_stages_outputs():
    states = stage_status(SUMMARY, running={"results/c/visual.h5"})
    assert states == {"ingest": "done", "masks": "stale", "extract": "missing", "asset": "stale", "visual": "running"}


def test_running_outputs_are_the_incomplete_markers_while_snakemake_holds_its_lock(tmp_path):
    markers = tmp_path / ".snakemake" / "incomplete"
    markers.mkdir(parents=True)
    (markers / base64.urlsafe_b64encode(b"results/c/visual.h5").decode()).write_text("")
    long_name = base64.urlsafe_b64encode(b"results/c/sim/a_long_scenario_name.camera.mp4").decode()
    (markers / f"@{long_name[:20]}").mkdir()
    (markers / f"@{long_name[:20]}" / long_name[20:]).write_text("")  # as Snakemake cuts a name longer than NAME_MAX
    assert running_outputs(tmp_path) == set()  # no lock: a run that ended, or was unlocked after being killed
    (tmp_path / ".snakemake" / "locks").mkdir()
    (tmp_path / ".snakemake" / "locks" / "0.output.lock").write_text("")
    assert running_outputs(tmp_path) == {"results/c/visual.h5", "results/c/sim/a_long_scenario_name.camera.mp4"}
