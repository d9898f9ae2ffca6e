"""profiles/slurm: the toy scene through the SLURM executor plugin, with stand-ins for SLURM's commands
(tests/slurm_standin.py) that record each submission and run the job on this machine."""

import json
import os
import re
import subprocess
import sys

from tests.conftest import REPO
from tests.slurm_standin import option
from tests.test_workflow import checkout
from wildsmoke.resources import GPU_STAGES

STANDIN_TOOLS = ("sbatch", "srun", "sacct", "squeue", "sinfo", "scontrol", "sacctmgr", "sshare")
TARGET = "results/toy/export.done"
JOB_RESOURCES = re.compile(r"^(?:rule|checkpoint) (\w+):\n(?:    .*\n)*?    resources: (.*)$", re.M)  # as Snakemake prints a job


def test_every_toy_job_is_submitted_with_its_declared_resources_and_the_workflow_completes(tmp_path):
    root = checkout(tmp_path / "repo")
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    for tool in STANDIN_TOOLS:
        (bin_dir / tool).symlink_to(REPO / "tests" / "slurm_standin.py")
    log = tmp_path / "submitted.jsonl"
    env = dict(os.environ, PYTHONPATH=str(root), PATH=f"{bin_dir}{os.pathsep}{os.environ['PATH']}", SLURM_STANDIN_LOG=str(log))
    command = [sys.executable, "-m", "snakemake", "--workflow-profile", "profiles/slurm", TARGET]
    command += ["--slurm-init-seconds-before-status-checks", "1", "--seconds-between-status-checks", "1"]
    command += ["--configfile", "config.yaml", "tests/fast.yaml", "--config", "gpus=1"]
    run = subprocess.run(command, cwd=root, env=env, capture_output=True, text=True)
    assert run.returncode == 0, (run.stdout + run.stderr)[-6000:]
    assert (root / TARGET).exists()
    # what Snakemake declared for each job, as it printed it: rule name and resources line
    declared = {}
    for rule, resources in JOB_RESOURCES.findall(run.stdout + run.stderr):
        declared.setdefault(rule, []).append(dict(re.findall(r"(\w+)=([^,]+)", resources)))
    jobs = [json.loads(line) for line in log.read_text().splitlines()]
    assert len({job["id"] for job in jobs}) == len(jobs)
    by_rule = {}
    for job in jobs:
        rule = re.fullmatch(r"rule_(\w+?)(?:_wildcards_.*)?", option(job["args"], "--comment")).group(1)
        by_rule.setdefault(rule, []).append(job["args"])
    expected = {"ingest", "annotate", "geometry", "masks", "dehaze", "extract", "cameras", "views", "physical", "visual"}
    assert expected | {"asset", "simulate", "export"} <= set(by_rule), sorted(by_rule)
    assert sorted(by_rule) == sorted(declared) and len(by_rule["simulate"]) == 2
    for rule, submissions in by_rule.items():
        for args in submissions:
            assert any(option(args, "-t") == d["runtime"] and option(args, "--mem") == d["mem_mb"] for d in declared[rule])
            assert int(option(args, "-t")) >= 10 and int(option(args, "--mem")) >= 1000
            gpus = option(args, "--gpus")
            assert (gpus == "1") == (rule in GPU_STAGES), (rule, args)
            if rule not in GPU_STAGES:
                assert option(args, "--cpus-per-task") is not None
    for job in jobs:
        assert (tmp_path / f"submitted.jsonl.{job['id']}.status").read_text() == "0"
