# All the workflow's Python: config validation, wildcard constraints, input functions.
import functools
import hashlib
import json
import os
import sys
from pathlib import Path

import h5py
from snakemake.utils import validate

from wildsmoke.cameras.model import CAMERA_BACKEND_MODULES, backend_settings
from wildsmoke.config import (
    PIPELINE_STAGES,
    STAGE_SECTIONS,
    SUITE_FILE,
    SUITE_STAGE_FILES,
    ConfigError,
    GivenSettings,
    add_suite_scenes,
    add_tradeoff_scenes,
    check_scenes,
    reference_frame,
    scene_section,
    schema_errors,
    synthetic_spec,
    tradeoff_points,
    train_frames,
)
from wildsmoke.presets import PRESETS
from wildsmoke.resources import REFERENCE_FRAMES, REFERENCE_SIDE_PX, job_resources
from wildsmoke.io.codehash import library_digest
from wildsmoke.io.integrity import ReadCheck
from wildsmoke.io.video import clip_shape

SCHEMA = workflow.source_path("../schemas/config.schema.yaml")

try:
    schema_errors(config, SCHEMA)
    add_suite_scenes(config)
    add_tradeoff_scenes(config)
    check_scenes(config)
except ConfigError as error:
    raise WorkflowError(str(error)) from None
GIVEN = GivenSettings.of(config)  # before the defaults: a setting the config writes beats a preset
validate(config, SCHEMA, set_default=True)

SCENES = config["scenes"]
SUITE = config["suite"]
TRADEOFF = tradeoff_points(config)

# Stage results are shared between workflows (scenes, checkouts) through Snakemake's
# between-workflow cache when a run asks for it with --cache; only then are the rules eligible
# (otherwise Snakemake warns once per rule). Snakemake refuses a benchmark on a cache-eligible
# rule, so the rules declare none; each stage's log ends with its time and memory instead
# (wildsmoke/io/runlog.py).
CACHING = workflow.workflow_settings is not None and workflow.workflow_settings.cache is not None

GPUS = config["gpus"]  # resource `gpu` of the stages that can use CUDA (wildsmoke/resources.py: GPU_STAGES)


wildcard_constraints:
    scene="|".join(SCENES) if SCENES else "^$",
    scenario="[A-Za-z][A-Za-z0-9_-]*",
    name="|".join(SUITE) if SUITE else "^$",


# The ablation switches (config `ablation`) the physical stage reads; `perturbation` is the visual stage's alone.
PHYSICAL_SWITCHES = ("extraction", "point_init", "multiview")


def scene(wildcards):
    return SCENES[wildcards.scene]


def settings_of(wildcards, stage):
    """The settings of ``stage`` the job's scene runs with: its section, preset and own settings (wildsmoke.config.scene_section)."""
    return scene_section(config, GIVEN, PRESETS, wildcards.scene, stage)


def stage_settings(stage):
    """Params function: :func:`settings_of` ``stage`` for the job's scene."""
    return lambda wildcards: settings_of(wildcards, stage)


# Earlier stages' outputs are read through once per version before a job that reads them is
# planned (wildsmoke/io/integrity.py): a corrupt one stops the run before any job deletes outputs.
READ_CHECK = ReadCheck(Path(".snakemake") / "wildsmoke" / "readable.json")


@functools.cache
def source_long_side(video):
    """The long side (px) of a scene's video as its header says; None where it cannot be read yet (made by a rule)."""
    try:
        return max(clip_shape(video)[1:])
    except (ValueError, OSError, IndexError):
        return None


def clip_size(wildcards):
    """(frames, long side px) a job works at: its scene's frames.total, and the video's long side capped at
    ingest.max_size (the cap where the video cannot be read; the reference size for jobs of no scene)."""
    name = getattr(wildcards, "scene", None)
    if name not in SCENES:
        return REFERENCE_FRAMES, REFERENCE_SIDE_PX
    cap = settings_of(wildcards, "ingest")["max_size"]
    return SCENES[name]["frames"]["total"], min(cap, source_long_side(SCENES[name]["video"]) or cap)


def job_resource(stage, name):
    """Resource function: what a job of ``stage`` (a STAGE_COSTS key, or a function of the job's wildcards
    giving one) asks for as ``name`` (mem_mb: MB, runtime: minutes; wildsmoke/resources.py), more on each retry."""

    def request(wildcards, attempt):
        cost = stage(wildcards) if callable(stage) else stage
        return job_resources(cost, *clip_size(wildcards), attempt)[name]

    return request


def checked(path):
    """``path``, an earlier stage's output, if it is missing or readable; else stop with one line naming it and its rule."""
    problem = READ_CHECK.problem(path)
    if problem is None:
        return path
    makers = [r.name for r in workflow.rules if r.is_producer(path)]
    settings = workflow.dag_settings
    if settings is not None and (
        settings.forceall or set(makers) & set(settings.forcerun) or (settings.forcetargets and path in settings.targets)
    ):
        return path  # asked to be rebuilt: its rule runs before anything reads it
    maker = makers[0] if makers else "?"
    message = (
        f"wildsmoke: error: {path} is unreadable ({problem}); rule {maker} makes it; "
        f"rebuild it with --forcerun {maker}, or delete it"
    )
    print(message, file=sys.stderr)
    raise WorkflowError(message)


def result(name):
    """Input function for results/{scene}/NAME, an earlier stage's output, checked readable (:func:`checked`)."""
    return lambda wildcards: checked(f"results/{wildcards.scene}/{name}")


def script_digest(name):
    """Digest of scripts/{name}.py and the library code it imports (see wildsmoke/io/codehash.py)."""
    return library_digest(Path(workflow.basedir) / "scripts" / f"{name}.py")


def cameras_digest(wildcards):
    """The cameras script's digest over the code the scene's backend runs: the backends' modules
    (wildsmoke/cameras/model.py CAMERA_BACKEND_MODULES) but that one are left out, so editing the
    structure from motion reruns no DUSt3R scene's cameras (nor, through cameras.h5, what follows)."""
    script = Path(workflow.basedir) / "scripts" / "cameras.py"
    chosen = CAMERA_BACKEND_MODULES[camera_backend(wildcards)]
    return library_digest(script, skip=tuple(CAMERA_BACKEND_MODULES.values()), also=(chosen,))


def video_input(wildcards):
    """The clip: a video file, or every frame file of a folder (so a touched frame is seen)."""
    from wildsmoke.io.video import frame_files

    video = scene(wildcards)["video"]
    return [str(p) for p in frame_files(video)] if os.path.isdir(video) else video


def annotated_frame(wildcards):
    """The frame the scene's reference mask or box annotates (config scenes.NAME.reference_frame)."""
    return reference_frame(scene(wildcards))


def reference_input(wildcards):
    mask = scene(wildcards).get("reference_mask")
    return {"mask": mask} if mask else {}


def mask_inputs(wildcards):
    """Masks to import, or (propagated masks, DUSt3R cameras) the geometry stage's depth that completes them."""
    folder = scene(wildcards).get("masks")
    if folder:
        return {"imported": folder}
    return {"geometry": checked(f"results/{wildcards.scene}/geometry.h5")} if camera_backend(wildcards) == "dust3r" else {}


def dehaze_weights_input(wildcards):
    """Official DehazeFormer weights to start fine-tuning from, when config gives them."""
    weights = settings_of(wildcards, "dehaze").get("weights")
    return {"weights": weights} if weights else {}


SHIPPED_VIEW_PRIOR = os.path.join(workflow.basedir, "wildsmoke", "views", "weights", "view_prior.pt")


def views_generator(wildcards):
    """sv4d | prior | builtin: config views.generator, or (auto) sv4d where the scene has SV4D clips, else builtin
    (the prior does not yet beat it on the development scenes: bench/results/view_prior.md)."""
    chosen = settings_of(wildcards, "views")["generator"]
    has_clips = bool(scene(wildcards).get("views"))
    if chosen == "auto":
        return "sv4d" if has_clips else "builtin"
    if chosen == "sv4d" and not has_clips:
        raise WorkflowError(f"config: views.generator = 'sv4d' but scene {wildcards.scene!r} has no `views` (SV4D clips) input")
    return chosen


def views_generator_input(wildcards):
    """The SV4D clips (sv4d), the view prior's weights (prior: views.prior_weights, or the shipped ones), or none."""
    generator = views_generator(wildcards)
    if generator == "sv4d":
        return {"imported": scene(wildcards)["views"]}
    if generator == "prior":
        return {"prior": settings_of(wildcards, "views")["prior_weights"] or SHIPPED_VIEW_PRIOR}
    return {}


def camera_backend(wildcards):
    """dust3r | transforms | builtin: config's choice, or (auto) the best input the scene has."""
    chosen = settings_of(wildcards, "cameras")["backend"]
    entry = scene(wildcards)
    if chosen == "auto":
        return "dust3r" if entry.get("dust3r") else "transforms" if entry.get("transforms") else "builtin"
    if chosen != "builtin" and not entry.get(chosen):
        raise WorkflowError(f"config: cameras.backend = {chosen!r} but scene {wildcards.scene!r} has no `{chosen}` input")
    return chosen


def camera_cost(wildcards):
    """The cameras stage's STAGE_COSTS key: the built-in SfM's own (COLMAP mappings, plane sweep) or the imports'."""
    return "cameras_builtin" if camera_backend(wildcards) == "builtin" else "cameras"


def mapping_threads(wildcards):
    """The cameras stage's threads: built-in, one a COLMAP mapping, all at once (Snakemake caps them at --cores); else 1."""
    return settings_of(wildcards, "cameras")["colmap_runs"] if camera_backend(wildcards) == "builtin" else 1


def dust3r_input(wildcards):
    """The scene's dust3r.npz, which only the geometry stage reads (scenes whose camera backend is dust3r)."""
    if camera_backend(wildcards) != "dust3r":
        raise WorkflowError(f"scene {wildcards.scene!r} has no geometry stage: its camera backend is not dust3r")
    return scene(wildcards)["dust3r"]


def camera_inputs(wildcards):
    """DUSt3R scenes: the geometry stage's result; calibrated ones: the transforms file; builtin: none."""
    backend = camera_backend(wildcards)
    if backend == "dust3r":
        return {"geometry": checked(f"results/{wildcards.scene}/geometry.h5")}
    return {backend: scene(wildcards)[backend]} if backend != "builtin" else {}


def transforms_video_name(wildcards):
    """The clip's file name, the key of its camera in transforms.json (transforms scenes; else None)."""
    return Path(scene(wildcards)["video"]).name if camera_backend(wildcards) == "transforms" else None


def smoke_type(wildcards):
    """light | dense: the scene's word, or the masks stage's decision for `smoke: auto`."""
    declared = scene(wildcards)["smoke"]
    if declared != "auto":
        return declared
    masks = checked(checkpoints.masks.get(scene=wildcards.scene).output.masks)
    with h5py.File(masks, "r") as f:
        return str(f.attrs["smoke_type"])


def extract_input(wildcards):
    inputs = {
        "frames": checked(f"results/{wildcards.scene}/frames.h5"),
        "masks": checked(f"results/{wildcards.scene}/masks.h5"),
    }
    if smoke_type(wildcards) == "light":
        inputs["background"] = checked(f"results/{wildcards.scene}/background.h5")
    else:
        inputs["cameras"] = checked(f"results/{wildcards.scene}/cameras.h5")  # their depth reveals the background
    return inputs


def gt_input(wildcards):
    gt = scene(wildcards).get("gt")
    if not gt:
        raise WorkflowError(f"scene {wildcards.scene!r} has no `gt`: metrics against ground truth need it")
    return gt


def views_input(wildcards):
    """The generated views, when multi-view supervision is on (ablation.multiview)."""
    return {"views": checked(f"results/{wildcards.scene}/views.h5")} if config["ablation"]["multiview"] else {}


def evaluate_input(wildcards):
    """Ground truth when the scene has it; the recovered background of a light scene (composite score)."""
    inputs = {}
    gt = scene(wildcards).get("gt")
    if gt:
        inputs["gt"] = gt
    if smoke_type(wildcards) == "light":
        inputs["background"] = checked(f"results/{wildcards.scene}/background.h5")
    return inputs


def frame_counts(wildcards):
    frames = scene(wildcards)["frames"]
    return frames["train"], frames["total"]


def scenarios(name):
    """The simulation scenarios of scene ``name`` (empty: no simulation job in its DAG)."""
    return SCENES[name].get("simulate", {})


def scenario_settings(wildcards):
    found = scenarios(wildcards.scene)
    if wildcards.scenario not in found:
        raise WorkflowError(
            f"scene {wildcards.scene!r} has no simulation scenario {wildcards.scenario!r} "
            f"(config scenes.{wildcards.scene}.simulate lists: {', '.join(found) or 'none'})"
        )
    return found[wildcards.scenario]


def simulation_outputs(wildcards):
    return {name: checked(f"results/{wildcards.scene}/sim/{name}.h5") for name in scenarios(wildcards.scene)}


def suite_inputs(stages):
    """{stage: [results/{name}/<that stage's metrics file> for every suite scene]}."""
    return {stage: [f"results/{name}/{SUITE_STAGE_FILES[stage]}" for name in SUITE] for stage in stages}


def stage_keys(wildcards):
    """{stage: digest of the settings of that stage and of every stage before it} over :func:`stage_logs`'
    stages: within one base scene's trade-off points, equal keys are the same job (wildsmoke/suite/tradeoff.py)."""
    chain, keys = hashlib.sha256(), {}
    for stage in stage_logs(wildcards):
        section = settings_of(wildcards, stage) if stage in STAGE_SECTIONS else None
        scenario = stage.removeprefix("simulate_") if stage.startswith("simulate_") else None
        chain.update(json.dumps([stage, section, scenarios(wildcards.scene).get(scenario)], sort_keys=True).encode())
        keys[stage] = chain.hexdigest()[:16]
    return keys


def stage_logs(wildcards):
    """{stage: its log} for every stage the scene's asset, simulations, export and evaluation run, in pipeline order."""
    name = wildcards.scene
    runs = {
        "geometry": camera_backend(wildcards) == "dust3r",
        "dehaze": smoke_type(wildcards) == "light",
        "views": config["ablation"]["multiview"],
    }
    stages = []
    for stage in PIPELINE_STAGES:
        if stage == "simulate":
            stages += [f"simulate_{scenario}" for scenario in scenarios(name)]
        elif runs.get(stage, True):
            stages.append(stage)
    return {stage: f"logs/{name}/{stage}.log" for stage in stages}
