"""A stage's threads (wildsmoke.io.runlog.set_threads): held in torch whether the stage loads torch before or after
its start, torch's deterministic algorithms on, no torch (seconds of start-up) in a stage that does not use it, and
no torch compiler in one that does (the project's Adam included)."""

import ast
import json
import os
import subprocess
import sys

import pytest

from tests.conftest import REPO
from wildsmoke.io.runlog import logged_usage

REPORT = (
    "import json, sys; mods = sys.modules; torch = mods.get('torch'); print(json.dumps({'torch': torch is not None, "
    "'compiler': 'torch._dynamo' in mods, 'threads': torch and torch.get_num_threads(), "
    "'deterministic': torch and torch.are_deterministic_algorithms_enabled(), "
    "'warn_only': torch and torch.is_deterministic_algorithms_warn_only_enabled()}))"
)


def stage(tmp_path, before: str, after: str = "") -> dict:
    """Run ``before``, a stage's start on 2 threads, then ``after`` in a fresh interpreter; what it reports, and its log."""
    log = tmp_path / "stage.log"
    script = f"{before}\nfrom wildsmoke.io.runlog import start\nstart({str(log)!r}, 'stage', threads=2)\n{after}\n{REPORT}"
    env = {k: v for k, v in os.environ.items() if k != "OMP_NUM_THREADS"}
    done = subprocess.run([sys.executable, "-c", script], env=dict(env, PYTHONPATH=str(REPO)), capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.splitlines()[-1]) | {"usage": logged_usage(log)}


def test_a_stage_without_torch_does_not_load_it_and_still_logs_its_machine(tmp_path):
    found = stage(tmp_path, "import numpy")
    assert not found["torch"]
    assert found["usage"]["threads"] == 2 and "cores" in found["usage"]["machine"] and found["usage"]["machine"].strip()


def test_a_stage_with_torch_runs_deterministic_algorithms_on_its_threads_without_the_compiler(tmp_path):
    found = stage(tmp_path, "import torch")
    assert found["threads"] == 2 and found["deterministic"] and found["warn_only"]
    assert not found["compiler"]  # torch.use_deterministic_algorithms would import it (1.5 s)


def test_fitting_with_the_projects_adam_does_not_import_torchs_compiler(tmp_path):
    fit = (
        "import torch\nfrom wildsmoke.core.optim import Adam\np = torch.zeros(3, requires_grad=True)\n"
        "opt = Adam([p], lr=0.1, weight_decay=0.1)\nfor _ in range(3):\n"
        "    opt.zero_grad(); (p - 1).pow(2).sum().backward(); opt.step()"
    )
    found = stage(tmp_path, "", fit)
    assert found["torch"] and not found["compiler"]  # torch.optim's step imports it (1.3-1.8 s a stage)


def test_a_torch_loaded_after_the_start_runs_on_the_stage_threads(tmp_path):
    found = stage(tmp_path, "", "import torch")
    assert found["threads"] == 2


# Stages whose work needs no torch on the scene kinds they serve (cameras: a scene with DUSt3R's; views: the built-in ones)
TORCH_FREE_STAGES = ("ingest", "annotate", "geometry", "cameras", "extract", "views", "export")


@pytest.mark.parametrize("name", TORCH_FREE_STAGES)
def test_a_stage_that_needs_no_torch_does_not_import_it(name, tmp_path):
    tree = ast.parse((REPO / "scripts" / f"{name}.py").read_text())
    # the script's own top-level imports (a branch may import torch where it needs it)
    modules = sorted({n.module for n in tree.body if isinstance(n, ast.ImportFrom) and n.module.startswith("wildsmoke")})
    assert modules
    assert not stage(tmp_path, f"import {', '.join(modules)}")["torch"]
