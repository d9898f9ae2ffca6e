import shutil
from pathlib import Path

import pytest

import wildsmoke
from wildsmoke.io import codehash


@pytest.fixture
def package(tmp_path, monkeypatch):
    """A copy of the wildsmoke package and a script, with codehash looking at the copy."""
    root = tmp_path / "wildsmoke"
    shutil.copytree(wildsmoke.__path__[0], root, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(codehash.wildsmoke, "__file__", str(root / "__init__.py"))
    script = tmp_path / "scripts" / "stage.py"
    script.parent.mkdir()
    script.write_text("from wildsmoke.clean.extract import light_smoke\nimport numpy\n")
    return root, script


def test_digest_follows_imports_transitively(package):
    root, script = package
    names = {p.relative_to(root.parent).as_posix() for p in codehash.library_files(script)}
    # extract imports reveal (which imports core.geometry), core.imaging and settings; the packages' __init__ always run
    assert {
        "scripts/stage.py",
        "wildsmoke/__init__.py",
        "wildsmoke/clean/__init__.py",
        "wildsmoke/clean/extract.py",
        "wildsmoke/clean/reveal.py",
        "wildsmoke/core/__init__.py",
        "wildsmoke/core/geometry.py",
        "wildsmoke/core/imaging.py",
        "wildsmoke/settings.py",
    } == names


def test_digest_changes_with_used_code_only(package):
    root, script = package
    before = codehash.library_digest(script)
    (root / "core" / "metrics.py").write_text((root / "core" / "metrics.py").read_text() + "\n# unrelated edit\n")
    assert codehash.library_digest(script) == before
    (root / "core" / "imaging.py").write_text((root / "core" / "imaging.py").read_text() + "\n# edit\n")
    assert codehash.library_digest(script) != before


def test_an_added_import_is_followed_after_the_file_is_parsed_once(package):
    root, script = package
    names = lambda: {p.name for p in codehash.library_files(script)}  # noqa: E731
    assert "metrics.py" not in names()
    script.write_text(script.read_text() + "from wildsmoke.core.metrics import iou\n")
    assert "metrics.py" in names()


SCRIPTS = Path(__file__).resolve().parents[1] / "scripts"


def covered(stage: str) -> set[str]:
    """The library files (relative to wildsmoke/) whose edit reruns ``stage``."""
    root = Path(wildsmoke.__file__).resolve().parent
    return {p.relative_to(root).as_posix() for p in codehash.library_files(SCRIPTS / f"{stage}.py") if p.is_relative_to(root)}


def stages_covering(prefix: str) -> set[str]:
    return {s.stem for s in SCRIPTS.glob("*.py") if any(f.startswith(prefix) for f in covered(s.stem))}


@pytest.mark.parametrize("stage", ["ingest", "masks", "dehaze", "extract", "cameras", "views"])
def test_an_edit_to_the_particle_code_reruns_no_stage_before_it(stage):
    assert not {f for f in covered(stage) if f.startswith(("particles/", "render/splat"))}


@pytest.mark.parametrize("part", ["cameras/sfm.py", "cameras/colmap.py"])
def test_an_edit_to_the_structure_from_motion_reruns_only_the_cameras_stage(part):
    """A DUSt3R scene's masks, dehaze and extract never run the builtin backend, so they do not rerun."""
    assert stages_covering(part) == {"cameras"}


def test_an_edit_to_the_volume_renderer_reruns_no_particle_stage():
    assert stages_covering("render/volume.py") == {
        "blender",  # its silhouettes
        "evaluate_views",
        "prior_data",  # renders the plumes it simulates
        "prior_model",  # reads them through prior_data's module (and reruns on a new dataset anyway)
        "simulate",
        "synthesize",
    }


def test_an_edit_to_the_simulator_reruns_only_simulate_and_the_scene_generators():
    """On a user's clip that is simulate, then export through its outputs; synthesize makes the suite's scenes,
    prior_data the view prior's training plumes, which prior_model reads through prior_data's module."""
    assert stages_covering("simulate/") == {"prior_data", "prior_model", "simulate", "synthesize"}


def test_the_geometry_stage_covers_only_the_dust3r_import():
    """DUSt3R's cameras and depth are made once, by code that needs no mask and no backend."""
    assert {f for f in covered("geometry") if f.startswith("cameras/")} == {"cameras/__init__.py", "cameras/pointmaps.py"}
    assert "io/dust3r.py" in covered("geometry")
    assert stages_covering("io/dust3r.py") == {"geometry"}  # no other stage opens dust3r.npz


@pytest.mark.parametrize("part", ["cameras/dust3r.py", "cameras/points.py", "cameras/world.py", "cameras/model.py"])
def test_an_edit_to_the_dust3r_point_selection_reruns_neither_geometry_nor_masks(part):
    """The masks read the geometry stage's depth: the cameras stage's backend is not theirs."""
    assert "cameras" in stages_covering(part)
    assert not {"geometry", "masks"} & stages_covering(part)


def _cameras_files(backend: str) -> set[str]:
    """The files the cameras digest of a ``backend`` scene covers (rules/common.smk cameras_digest)."""
    from wildsmoke.cameras.model import CAMERA_BACKEND_MODULES

    root = Path(wildsmoke.__file__).resolve().parent
    files = codehash.library_files(
        SCRIPTS / "cameras.py", skip=tuple(CAMERA_BACKEND_MODULES.values()), also=(CAMERA_BACKEND_MODULES[backend],)
    )
    return {p.relative_to(root).as_posix() for p in files if p.is_relative_to(root)}


def test_a_dust3r_scenes_cameras_digest_leaves_out_the_structure_from_motion():
    """So that editing the SfM reruns no DUSt3R scene's cameras, nor dehaze and extract after them."""
    dust3r, builtin = _cameras_files("dust3r"), _cameras_files("builtin")
    assert not {"cameras/sfm.py", "cameras/colmap.py", "cameras/transforms.py"} & dust3r
    assert {"cameras/sfm.py", "cameras/colmap.py"} <= builtin and "cameras/dust3r.py" in dust3r
    assert "cameras/transforms.py" not in builtin  # another backend's module, which the SfM does not import
    assert "cameras/stereo.py" in builtin and "cameras/stereo.py" not in dust3r  # the sweep runs on builtin scenes only
    assert "cameras/transforms.py" in _cameras_files("transforms")


def test_the_backends_digests_together_cover_all_the_cameras_code():
    """Nothing the dispatcher imports is dropped from every backend's digest: the skipped modules are
    exactly the ones it dispatches to."""
    from wildsmoke.cameras.model import CAMERA_BACKEND_MODULES

    dispatched = codehash._imported_modules((Path(wildsmoke.__file__).parent / "cameras" / "backends.py").read_text())
    assert set(CAMERA_BACKEND_MODULES.values()) <= dispatched
    union = set().union(*(_cameras_files(b) for b in CAMERA_BACKEND_MODULES))
    assert union == covered("cameras")
