"""The real DAG on the toy scene: content-addressed stages, provenance, the between-workflow cache.

Each test module run makes the toy scene's clean smoke twice (once run, once taken from
the cache) in copies of this checkout, with a short dehazing fine-tune (tests/fast.yaml).
"""

import json
import os
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest

from tests.conftest import REPO
from wildsmoke.io.runlog import logged_usage

SHIPPED = ["Snakefile", "rules", "scripts", "schemas", "profiles", "wildsmoke", "config.yaml", "data/toy", "tests/fast.yaml"]
TARGET = "results/toy/extraction_metrics.json"
VIEWS = "results/toy/views.h5"
ASSET_METRICS = "results/toy/metrics.json"
EXPORT = "results/toy/export.done"
COST = "results/toy/cost.md"
SCENARIOS = ("wind", "obstacle")  # config.yaml's toy scenarios
ALL_STAGES = {
    "ingest",
    "annotate",
    "geometry",
    "masks",
    "dehaze",
    "extract",
    "evaluate_extraction",
    "cameras",
    "views",
    "physical",
    "visual",
    "asset",
    "evaluate",
}


def checkout(root):
    """A copy of this checkout's workflow; its own wildsmoke is the one imported (PYTHONPATH)."""
    for name in SHIPPED:
        source, target = REPO / name, root / name
        target.parent.mkdir(parents=True, exist_ok=True)
        if source.is_dir():
            shutil.copytree(source, target, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy2(source, target)
    return root


def run(root, *args, cache=None, configs=("config.yaml", "tests/fast.yaml")):
    """Run Snakemake in ``root`` (targets first, then the config files) -> (exit code, output)."""
    env = dict(os.environ, PYTHONPATH=str(root))
    if cache is not None:
        env["SNAKEMAKE_OUTPUT_CACHE"] = str(cache)
    command = [sys.executable, "-m", "snakemake", "--cores", "2", *args, "--configfile", *configs]
    result = subprocess.run(command, cwd=root, env=env, capture_output=True, text=True)
    return result.returncode, result.stdout + result.stderr


def snakemake(root, *args, **kwargs):
    code, output = run(root, *args, **kwargs)
    assert code == 0, output[-6000:]
    return output


def planned(output):
    """The jobs a (dry) run lists in its job stats table, as {rule: count}."""
    if "Nothing to be done" in output:
        return {}
    table = output.split("Job stats:")[1]
    jobs = dict(re.findall(r"^(\w+)\s+(\d+)$", table, re.M))
    jobs.pop("total", None)
    return {k: int(v) for k, v in jobs.items()}


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    root = checkout(tmp_path_factory.mktemp("checkout"))
    snakemake(root, TARGET, VIEWS, ASSET_METRICS, EXPORT, COST)
    return root


def test_first_run_makes_every_stage_with_logs_timings_and_previews(built):
    for stage in ALL_STAGES:
        usage = logged_usage(built / "logs" / "toy" / f"{stage}.log")
        assert usage is not None and usage["s"] > 0 and usage["max_rss_mib"] > 0, stage
    for preview in [
        "frames.png",
        "reference_overlay.png",
        "masks.png",
        "background.png",
        "smoke.png",
        "dehaze/loss.png",
        "cameras.png",
        "views.png",
        "physical.png",
        "visual.png",
        "asset.png",
        "input_view.mp4",
        "novel_view.mp4",
    ]:
        assert (built / "results" / "toy" / preview).stat().st_size > 0, preview
    metrics = json.loads((built / TARGET).read_text())["metrics"]
    assert 0.0 <= metrics["mask_iou"] <= 1.0
    assert metrics["smoke_type"] == "light"


def test_cost_lists_every_stage_the_asset_ran_with_its_figures(built):
    toy = built / "results" / "toy"
    report = json.loads((toy / "cost.json").read_text())
    stages = report["stages"]
    wanted = ALL_STAGES - {"evaluate_extraction"} | {f"simulate_{name}" for name in SCENARIOS} | {"export"}
    assert set(stages) == wanted
    for stage, usage in stages.items():
        assert usage["s"] > 0 and usage["cpu_s"] > 0 and usage["threads"] >= 1 and "cores" in usage["machine"], stage
    assert report["totals"]["s"] == pytest.approx(sum(u["s"] for u in stages.values()))
    assert report["totals"]["max_rss_mib"] == max(u["max_rss_mib"] for u in stages.values())
    table = (toy / "cost.md").read_text()
    assert all(f"| {stage} | {stages[stage]['s']:.1f} |" in table for stage in stages)
    assert (toy / "cost.png").stat().st_size > 0


def test_second_run_runs_nothing(built):
    assert planned(snakemake(built, TARGET, VIEWS, ASSET_METRICS, EXPORT, COST)) == {}


def test_status_shows_every_stage_done_and_a_changed_setting_stale(built):
    def status(*configs):
        command = [sys.executable, "-m", "wildsmoke.cli", "status", "toy", "--configfile", "config.yaml", *configs]
        run = subprocess.run(command, cwd=built, env=dict(os.environ, PYTHONPATH=str(built)), capture_output=True, text=True)
        assert run.returncode == 0, run.stderr
        return dict(line.split() for line in run.stdout.splitlines()[1:])

    states = status("tests/fast.yaml")
    assert set(states) >= {"ingest", "masks", "dehaze", "cameras", "physical", "visual", "asset", "simulate", "export"}
    assert set(states.values()) == {"done"}, states
    (built / "more_steps.yaml").write_text("scenes: {toy: {simulate: {wind: {steps: 7}}}}\n")
    changed = status("tests/fast.yaml", "more_steps.yaml")
    assert changed["simulate"] == "stale" and changed["asset"] == "done", changed


def test_scenarios_run_only_their_effects_and_export_reads_back(built):
    import h5py

    from wildsmoke.io.ply import read_splat_ply
    from wildsmoke.io.vdb import read_vdb, verify_vdb_file

    toy = built / "results" / "toy"
    for name, wanted, unwanted in (("wind", "wind", "obstacle"), ("obstacle", "obstacle", "wind")):
        with h5py.File(toy / "sim" / f"{name}.h5") as f:
            operators = json.loads(f.attrs["operators"])
            assert wanted in operators and "buoyancy" in operators and unwanted not in operators, name
            density, velocity = f["density"][()], f["velocity"][()]
            origin, voxel = f.attrs["origin"], float(f.attrs["voxel_size"])
        assert density.shape[0] == 7 and velocity.shape == density.shape + (3,) and np.isfinite(velocity).all()
        for preview in (f"{name}.camera.mp4", f"{name}.top.mp4", f"{name}.png"):
            assert (toy / "sim" / preview).stat().st_size > 0
        assert (built / "logs" / "toy" / f"simulate_{name}.log").exists()
    files = sorted((toy / "vdb" / "obstacle").glob("density.*.vdb"))
    assert [p.name for p in files[:2]] == ["density.0001.vdb", "density.0002.vdb"] and len(files) == 7
    grids = read_vdb(files[-1])  # the independent reader, not libopenvdb
    assert set(grids) == {"density", "vel"} and grids["density"].value_type == "float" and grids["vel"].value_type == "vec3s"
    np.testing.assert_allclose(grids["density"].voxel_size, voxel, rtol=1e-9)
    report = verify_vdb_file(files[-1], density[-1], velocity[-1], origin, voxel)
    assert report["density"]["value_error"] <= 1e-6 and report["density"]["active_voxels"] > 0
    done = json.loads((toy / "export.done").read_text())
    assert set(done["vdb"]) == {"reconstruction", *SCENARIOS} and done["vdb"]["reconstruction"]["files"] == 32
    env = dict(os.environ, PYTHONPATH=str(built))
    shown = subprocess.run(
        [sys.executable, "-m", "wildsmoke.cli", "inspect", str(files[-1])],
        cwd=built,
        env=env,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "grid density (float)" in shown and "grid vel (vec3s)" in shown
    plys = sorted((toy / "ply").glob("frame.*.ply"))
    assert len(plys) == 32 and len(read_splat_ply(plys[0])["positions"]) == done["ply"]["splats"][0]


def test_a_scene_without_scenarios_has_no_simulation_job(built):
    jobs = planned(snakemake(built, "results/toy_copy/export.done", "-n"))
    assert "export" in jobs and "simulate" not in jobs


def test_the_asset_is_valid_and_evaluated_against_ground_truth(built):
    from wildsmoke.io.asset import validate_asset

    assert validate_asset(built / "results" / "toy" / "asset.h5") == []
    metrics = json.loads((built / ASSET_METRICS).read_text())["metrics"]
    for key in ("reconstruction", "novel_view", "future_input_view", "future_novel_view", "composite"):
        assert 0 < metrics[key]["psnr"] < 100 and 0 < metrics[key]["black_psnr"] < 100, key
    assert metrics["future_input_view"]["frames"] == 4 and metrics["reconstruction"]["frames"] == 28


def test_touching_inputs_or_code_runs_nothing(built):
    for name in ["video.mp4", "reference_mask.png", "gt.npz"]:
        os.utime(built / "data" / "toy" / name)
    for code in [*(built / "scripts").glob("*.py"), *(built / "wildsmoke").rglob("*.py")]:
        os.utime(code)  # as a checkout or a copy leaves them: same content, new mtime
    assert planned(snakemake(built, TARGET, VIEWS, ASSET_METRICS, EXPORT, "-n")) == {}


def test_a_stage_parameter_reruns_that_stage_and_what_depends_on_it(built, tmp_path):
    override = tmp_path / "override.yaml"
    override.write_text("evaluate: {gt_alpha_threshold: 0.05}\n")
    configs = ("config.yaml", "tests/fast.yaml", str(override))
    assert planned(snakemake(built, TARGET, "-n", configs=configs)) == {"evaluate_extraction": 1}
    override.write_text("masks: {smoothing_sigma: 2.5}\n")
    jobs = planned(snakemake(built, TARGET, "-n", configs=configs))
    assert set(jobs) == {"masks", "cameras", "dehaze", "extract", "evaluate_extraction"}
    override.write_text("views: {offsets: [-10, 10]}\n")
    assert planned(snakemake(built, TARGET, VIEWS, "-n", configs=configs)) == {"views": 1}
    override.write_text("geometry: {conf_threshold: 3.0}\n")  # the depth that completes the masks and reveals the background
    assert planned(snakemake(built, TARGET, VIEWS, "-n", configs=configs)) == {
        "geometry": 1,
        "masks": 1,
        "cameras": 1,
        "dehaze": 1,
        "extract": 1,
        "evaluate_extraction": 1,
        "views": 1,
    }
    override.write_text("cameras: {sift_features: 500}\n")  # the built-in SfM's: a DUSt3R scene's cameras do not read it
    assert planned(snakemake(built, TARGET, VIEWS, "-n", configs=configs)) == {}
    override.write_text("evaluate: {view_frame_stride: 3}\n")  # the views' scores only
    assert planned(snakemake(built, TARGET, "-n", configs=configs)) == {}
    override.write_text("visual: {copies_per_point: 2, first_frame_iterations: 10, iterations_per_frame: 3}\n")
    assert planned(snakemake(built, ASSET_METRICS, "-n", configs=configs)) == {"visual": 1, "asset": 1, "evaluate": 1}
    override.write_text("asset: {grid_resolution: 20}\n")
    assert planned(snakemake(built, ASSET_METRICS, "-n", configs=configs)) == {"asset": 1, "evaluate": 1}
    override.write_text("scenes: {toy: {simulate: {wind: {steps: 5}}}}\n")
    assert planned(snakemake(built, EXPORT, "-n", configs=configs)) == {"simulate": 1, "export": 1}
    override.write_text("scenes: {toy: {settings: {visual: {iterations_per_frame: 3}}}}\n")  # one scene's own setting
    assert planned(snakemake(built, ASSET_METRICS, "-n", configs=configs)) == {"visual": 1, "asset": 1, "evaluate": 1}
    override.write_text("scenes: {toy: {settings: {asset: {grid_resolution: 24}}}}\n")  # tests/fast.yaml's value
    assert planned(snakemake(built, ASSET_METRICS, "-n", configs=configs)) == {}  # the same settings: nothing runs
    override.write_text("ablation: {perturbation: false}\n")  # the visual stage's switch: the physical stage does not read it
    assert planned(snakemake(built, ASSET_METRICS, "-n", configs=configs)) == {
        "visual": 1,
        "asset": 1,
        "evaluate": 1,
    }


@pytest.mark.parametrize(
    "path, stages",
    [
        # the masks' completion fits the haze model too: masks and all after them
        ("wildsmoke/clean/extract.py", {"masks", "cameras", "dehaze", "extract", "evaluate_extraction"}),
        ("scripts/extract.py", {"extract", "evaluate_extraction"}),
        # the built-in backend's: the toy (a DUSt3R scene) runs none of it
        ("wildsmoke/cameras/sfm.py", set()),
    ],
)
def test_editing_library_or_script_code_reruns_the_stages_that_use_it(built, path, stages):
    code = built / path
    original = code.read_text()
    try:
        code.write_text(original + "\n# an edit\n")
        assert set(planned(snakemake(built, TARGET, "-n"))) == stages
    finally:
        code.write_text(original)
    assert planned(snakemake(built, TARGET, "-n")) == {}


def test_the_stages_that_can_use_cuda_log_and_record_their_device(built):
    import torch

    from wildsmoke.io.h5 import read_attrs

    expected = "cuda" if torch.cuda.is_available() else "cpu"
    for stage, output in (("dehaze", "background.h5"), ("simulate_wind", "sim/wind.h5")):
        provenance = read_attrs(built / "results" / "toy" / output)["provenance"]
        assert provenance["device"].split()[0] == expected, stage
        assert f"device: {provenance['device']}" in (built / "logs" / "toy" / f"{stage}.log").read_text()


def test_every_output_carries_provenance(built):
    env = dict(os.environ, PYTHONPATH=str(built))
    for name in [
        "frames.h5",
        "reference_mask.png",
        "geometry.h5",
        "masks.h5",
        "background.h5",
        "dehaze/model.pt",
        "smoke.h5",
        "extraction_metrics.json",
        "smoke.png",
        "cameras.h5",
        "points.h5",
        "views.h5",
        "physical.h5",
        "visual.h5",
        "asset.h5",
        "predictions.h5",
        "metrics.json",
        "sim/wind.h5",
        "sim/obstacle.png",
        "export.done",
    ]:
        shown = subprocess.run(
            [sys.executable, "-m", "wildsmoke.cli", "inspect", f"results/toy/{name}"],
            cwd=built,
            env=env,
            capture_output=True,
            text=True,
            check=True,
        ).stdout
        assert "stage: " in shown and "wildsmoke version: 0.1.0" in shown and "params: " in shown, name
        assert re.search(r"input \w+: \S+ sha256 [0-9a-f]{16}", shown), name


def test_between_workflow_cache_serves_another_scene_in_another_checkout(tmp_path):
    cache = tmp_path / "cache"
    cache.mkdir()
    first = checkout(tmp_path / "first")
    # targets before --cache, which takes rule names
    snakemake(first, "results/toy/smoke.h5", "--cache", cache=cache)
    second = checkout(tmp_path / "second")
    output = snakemake(second, "results/toy_copy/smoke.h5", "--cache", cache=cache)
    # every stage came from the cache: no job ran, so every log is empty
    for stage in {"ingest", "annotate", "masks", "cameras", "dehaze", "extract"}:
        assert (second / "logs" / "toy_copy" / f"{stage}.log").stat().st_size == 0, stage
    assert "Symlinking output file results/toy_copy/smoke.h5 from cache" in output
    assert (second / "results" / "toy_copy" / "smoke.h5").read_bytes() == (first / "results" / "toy" / "smoke.h5").read_bytes()


def _scene_yaml(name, **entry):
    base = {
        "video": "data/toy/video.mp4",
        "reference_mask": "data/toy/reference_mask.png",
        "smoke": "light",
        "frames": {"total": 32, "train": 28},
    }
    base.update(entry)
    return json.dumps({"scenes": {name: base}})


@pytest.mark.parametrize(
    "entry, stage, message",
    [
        ({"video": "bad/corrupt.mp4"}, "ingest", r"bad/corrupt.mp4: (cannot open as a video|no frame could be decoded)"),
        (
            {"frames": {"total": 40, "train": 36}},
            "ingest",
            r"data/toy/video.mp4: decoded 32 frames, expected at least frames.total = 40",
        ),
        ({"reference_mask": "bad/small.png"}, "annotate", r"bad/small.png: mask is 10x10 \(WxH\), expected the video's 96x96"),
        ({"reference_mask": "bad/empty.png"}, "annotate", r"bad/empty.png: the reference mask marks no smoke"),
        ({"masks": "bad/masks"}, "masks", r"bad/masks: holds 1 mask PNGs, expected one a frame, frames.total = 32"),
        ({"dust3r": "bad/broken.npz"}, "geometry", r"bad/broken.npz: not an .npz archive \(not a zip archive, or truncated"),
    ],
)
def test_bad_input_gives_one_clear_line_and_keeps_earlier_results(built, tmp_path, entry, stage, message):
    import cv2
    import numpy as np

    bad = built / "bad"
    (bad / "masks").mkdir(parents=True, exist_ok=True)
    (bad / "corrupt.mp4").write_bytes(b"not a video" * 64)
    cv2.imwrite(str(bad / "small.png"), np.full((10, 10), 255, np.uint8))
    cv2.imwrite(str(bad / "empty.png"), np.zeros((96, 96), np.uint8))
    cv2.imwrite(str(bad / "masks" / "0000.png"), np.zeros((96, 96), np.uint8))
    (bad / "broken.npz").write_bytes(b"not a DUSt3R export")
    before = {p: p.stat().st_mtime_ns for p in (built / "results" / "toy").rglob("*") if p.is_file()}
    override = tmp_path / "bad.yaml"
    override.write_text(_scene_yaml("bad", **entry))
    code, output = run(built, "results/bad/smoke.h5", configs=("config.yaml", "tests/fast.yaml", str(override)))
    assert code != 0
    lines = [line for line in output.splitlines() if line.startswith(f"wildsmoke {stage}: error:")]
    assert len(lines) == 1 and re.search(message, lines[0]), output[-3000:]
    if stage != "ingest":
        assert (built / "results" / "bad" / "frames.h5").exists()  # the earlier stage's result is kept
    assert before == {p: p.stat().st_mtime_ns for p in (built / "results" / "toy").rglob("*") if p.is_file()}


def test_a_corrupt_result_stops_the_run_with_one_line_and_loses_nothing(built, tmp_path):
    from wildsmoke.io.integrity import h5_problem

    root = tmp_path / "copy"
    shutil.copytree(built, root, symlinks=True)
    masks = root / "results" / "toy" / "masks.h5"
    masks.write_bytes(masks.read_bytes()[: masks.stat().st_size // 2])  # a copy cut short
    others = {p: p.stat().st_mtime_ns for p in (root / "results" / "toy").rglob("*") if p.is_file() and p != masks}
    for attempt in range(2):  # the same clear stop every time, not a traceback in a log
        code, output = run(root, TARGET)
        assert code != 0
        lines = [line for line in output.splitlines() if line.startswith("wildsmoke: error:")]
        assert len(lines) == 1, output[-3000:]
        assert "results/toy/masks.h5 is unreadable (not a readable HDF5 file" in lines[0]
        assert "rule masks makes it; rebuild it with --forcerun masks, or delete it" in lines[0]
        assert others == {p: p.stat().st_mtime_ns for p in others if p.exists()} and all(p.exists() for p in others)
    snakemake(root, TARGET, "--forcerun", "masks")
    assert h5_problem(masks) is None


def test_a_typo_in_the_config_stops_before_any_job(built, tmp_path):
    override = tmp_path / "typo.yaml"
    override.write_text(_scene_yaml("typo", smoke="ligth"))
    code, output = run(built, "results/typo/smoke.h5", configs=("config.yaml", str(override)))
    assert code != 0
    assert "scenes.typo.smoke = 'ligth'" in output and "light" in output
    assert not (built / "results" / "typo").exists()


def test_ablation_table_has_every_row_and_finite_scores(built):
    snakemake(built, "results/toy/ablation.md")
    table = (built / "results" / "toy" / "ablation.md").read_text()
    rows = json.loads((built / "results" / "toy" / "ablation.json").read_text())["rows"]
    assert [r["row"] for r in rows] == [
        "baseline",
        "+ smoke extraction",
        "+ point initialisation",
        "+ local pose perturbation",
        "+ multi-view supervision",
    ]
    for row in rows:
        for key in ("novel_view", "future_input_view", "future_novel_view"):
            assert 0 < row["scores"][key]["psnr"] < 100, (row["row"], key)
        assert row["row"] in table


def test_a_dense_scene_has_no_dehaze_job_and_its_opacity_is_not_the_mask(built, tmp_path):
    import h5py

    from wildsmoke.clean.extract import masked_smoke
    from wildsmoke.core.metrics import psnr

    override = tmp_path / "dense.yaml"
    override.write_text(_scene_yaml("toy_dense", smoke="dense", gt="data/toy/gt.npz"))
    configs = ("config.yaml", "tests/fast.yaml", str(override))
    target = "results/toy_dense/extraction_metrics.json"
    # no dehaze; the cameras (builtin here: the scene has no dust3r.npz) would give the depth that reveals the background
    dry = snakemake(built, target, "-n", configs=configs)
    assert set(planned(dry)) == {
        "ingest",
        "annotate",
        "masks",
        "cameras",
        "extract",
        "evaluate_extraction",
    }
    snakemake(built, target, configs=configs)
    # COLMAP's mappings run at once on both cores; the DUSt3R import of toy took one
    assert re.search(r"rule cameras:\n(?:\s+\w+: .*\n)*?\s+threads: 2\n", dry)
    assert " on 2 threads;" in (built / "logs" / "toy_dense" / "cameras.log").read_text()
    assert " on 1 threads;" in (built / "logs" / "toy" / "cameras.log").read_text()
    results = built / "results" / "toy_dense"
    with h5py.File(results / "smoke.h5") as f:
        smoke, alpha = f["smoke"][()], f["alpha"][()]
        assert f.attrs["smoke_type"] == "dense" and 0 < f.attrs["smoke_grey"] <= 1
    with h5py.File(results / "masks.h5") as f:
        masks = f["masks"][()]
    assert np.isfinite(alpha).all() and alpha.min() >= 0 and np.all(alpha <= masks + 1e-6)
    truth = np.load(built / "data" / "toy" / "gt.npz")["alpha_input"][: len(alpha)].astype(np.float32)
    measured = json.loads((results / "extraction_metrics.json").read_text())["metrics"]
    assert measured["opacity_psnr"] == pytest.approx(psnr(alpha, truth), abs=1e-3)
    assert measured["opacity_psnr"] > psnr(masks, truth) + 3.0  # thin smoke: the mask's opacity 1 is far off
    # the radiance comes from the same fit: the masked grey frame would count the background as smoke
    with h5py.File(results / "frames.h5") as f:
        masked, _ = masked_smoke(f["frames"][()], masks)
    smoke_truth = np.load(built / "data" / "toy" / "gt.npz")["smoke_input"][: len(smoke)].astype(np.float32)
    assert measured["smoke_psnr"] == pytest.approx(psnr(smoke, smoke_truth), abs=1e-3)
    assert measured["smoke_psnr"] > psnr(masked, smoke_truth) + 5.0  # measured 29.3 against 18.2 dB on toy's bench masks
    assert (results / "smoke.png").exists() and not (results / "background.h5").exists()


def test_the_view_prior_generator_runs_on_the_shipped_weights(built, tmp_path):
    # last in this file: it leaves the toy's views made by the prior
    import h5py

    override = tmp_path / "prior.yaml"
    override.write_text("views: {generator: prior}\n")
    configs = ("config.yaml", "tests/fast.yaml", str(override))
    assert planned(snakemake(built, VIEWS, "-n", configs=configs)) == {"views": 1}
    with h5py.File(built / VIEWS) as f:
        builtin_images = f["images"][()]
    snakemake(built, VIEWS, configs=configs)
    with h5py.File(built / VIEWS) as f:
        images, alpha = f["images"][()], f["alpha"][()]
        assert f.attrs["backend"] == "prior"
    assert images.shape == builtin_images.shape and np.isfinite(images).all() and 0 <= alpha.min() <= alpha.max() <= 1
    assert 0 < np.abs(images - builtin_images).mean() < 0.05  # a correction of the built-in views, not another image
    assert "view prior" in (built / "logs" / "toy" / "views.log").read_text()
    assert planned(snakemake(built, VIEWS, "-n", configs=configs)) == {}
    override.write_text("views: {generator: prior, prior_weights: missing.pt}\n")
    code, output = run(built, VIEWS, "-n", configs=configs)
    assert code != 0 and "missing.pt" in output
