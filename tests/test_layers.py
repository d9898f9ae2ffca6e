"""The numerics layer does no file I/O: it imports neither wildsmoke.io nor h5py nor Snakemake."""

import subprocess
import sys

import pytest

from tests.conftest import REPO

NUMERICS = ["imaging", "metrics", "masks", "dehaze", "extract", "annotate", "preview", "cameras", "views", "losses",
            "splat", "pbf", "particles", "physical", "visual", "asset", "evaluation",
            "eulerian", "eulerian_reference", "simulation", "synthetic", "suite"]


@pytest.mark.parametrize("module", NUMERICS)
def test_numerics_import_no_io(module):
    code = (
        f"import sys, wildsmoke.{module}; "
        "bad = [m for m in sys.modules if m.startswith(('wildsmoke.io', 'h5py', 'snakemake', 'wildsmoke.cli'))]; "
        "print(bad); sys.exit(1 if bad else 0)"
    )
    result = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True)
    assert result.returncode == 0, f"wildsmoke.{module} imports I/O: {result.stdout} {result.stderr[-500:]}"
