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
    script.write_text("from wildsmoke.extract import light_smoke\nimport numpy\n")
    return root, script


def test_digest_follows_imports_transitively(package):
    root, script = package
    names = {p.relative_to(root.parent).as_posix() for p in codehash.library_files(script)}
    # extract imports imaging; the package __init__ always runs
    assert {"scripts/stage.py", "wildsmoke/__init__.py", "wildsmoke/extract.py", "wildsmoke/imaging.py"} == names


def test_digest_changes_with_used_code_only(package):
    root, script = package
    before = codehash.library_digest(script)
    (root / "metrics.py").write_text((root / "metrics.py").read_text() + "\n# unrelated edit\n")
    assert codehash.library_digest(script) == before
    (root / "imaging.py").write_text((root / "imaging.py").read_text() + "\n# edit\n")
    assert codehash.library_digest(script) != before


def test_an_added_import_is_followed_after_the_file_is_parsed_once(package):
    root, script = package
    names = lambda: {p.name for p in codehash.library_files(script)}  # noqa: E731
    assert "metrics.py" not in names()
    script.write_text(script.read_text() + "from wildsmoke.metrics import iou\n")
    assert "metrics.py" in names()


UPSTREAM_STAGES = ("ingest", "masks", "dehaze", "extract", "cameras", "views")
PARTICLE_MODULES = {"particles.py", "splat.py", "pbf.py", "physical.py", "visual.py", "taichi_runtime.py"}


@pytest.mark.parametrize("stage", UPSTREAM_STAGES)
def test_an_edit_to_the_particle_code_reruns_no_stage_before_it(stage):
    scripts = Path(__file__).resolve().parents[1] / "scripts"
    covered = {p.name for p in codehash.library_files(scripts / f"{stage}.py")}
    assert f"{stage}.py" in covered
    assert not covered & PARTICLE_MODULES, f"scripts/{stage}.py's digest covers {sorted(covered & PARTICLE_MODULES)}"
