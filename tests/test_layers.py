"""Layers run one way: the numerics (every library module outside io/, config, cli and schema) do no file I/O.

They import neither wildsmoke.io nor wildsmoke.config, wildsmoke.cli, h5py nor Snakemake; the
list of modules is the package as it is on disk, so a new module is checked without being named.
"""

import subprocess
import sys
from pathlib import Path

import pytest

import wildsmoke
from tests.conftest import REPO

PACKAGE = Path(wildsmoke.__file__).resolve().parent
NOT_NUMERICS = ("io", "config", "cli", "schema")
FORBIDDEN = ("wildsmoke.io", "wildsmoke.config", "wildsmoke.cli", "h5py", "snakemake")


def numerics_modules() -> list[str]:
    names = []
    for file in sorted(PACKAGE.rglob("*.py")):
        parts = file.relative_to(PACKAGE).with_suffix("").parts
        if parts[0] in NOT_NUMERICS or parts[0].startswith("_") or parts[-1] == "__init__":
            continue
        names.append(".".join(("wildsmoke",) + parts))
    return names


def test_the_walk_finds_each_phase():
    found = {name.split(".")[1] for name in numerics_modules()}
    assert {"core", "clean", "cameras", "views", "render", "particles", "asset", "simulate", "suite"} <= found


def test_every_package_init_is_empty():
    """No re-exports: a stage's code digest covers exactly the files it imports."""
    inits = [p for p in PACKAGE.rglob("__init__.py") if p.parent != PACKAGE]
    assert inits and all(p.read_text().strip() == "" for p in inits), [str(p) for p in inits if p.read_text().strip()]


@pytest.mark.parametrize("module", numerics_modules())
def test_numerics_import_no_io(module):
    code = (
        f"import sys, {module}; "
        f"bad = [m for m in sys.modules if m.startswith({FORBIDDEN!r})]; "
        "print(bad); sys.exit(1 if bad else 0)"
    )
    result = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True)
    assert result.returncode == 0, f"{module} imports I/O: {result.stdout} {result.stderr[-500:]}"
