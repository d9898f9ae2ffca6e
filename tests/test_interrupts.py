"""Interrupted and damaged runs: a stage script ends with its workflow, stale temp files are swept, a corrupt result is named.

The workflow case starts Snakemake on a copy of the toy scene, kills it with SIGKILL while the
dehaze stage runs, and checks that no stage script lives on, no temp file stays, and that
Snakemake's own advice (--unlock, --rerun-incomplete) then finishes the run.
"""

import os
import re
import signal
import subprocess
import sys
import textwrap
import time

import h5py
import numpy as np
import pytest

from tests.conftest import REPO
from tests.test_workflow import checkout, run, snakemake
from wildsmoke.io.atomic import stale_temporaries
from wildsmoke.io.h5 import read_h5, write_h5
from wildsmoke.io.integrity import ReadCheck, h5_problem, png_problem
from wildsmoke.io.runlog import logged_usage, sweep_stale_temporaries

GONE_WITHIN_S = 15.0  # a stage script must be gone this long after its snakemake died (watcher + unwinding)


def _alive(pid: int) -> bool:
    try:
        state = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _wait_gone(pid: int, timeout: float = GONE_WITHIN_S) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if not _alive(pid):
            return True
        time.sleep(0.1)
    return False


def test_sweep_removes_only_the_temp_files_of_the_given_outputs(tmp_path):
    output, other = tmp_path / "masks.h5", tmp_path / "frames.h5"
    output.write_bytes(b"good")
    stale = [tmp_path / ".masks.h5.k2j4.tmp", tmp_path / ".masks.h5.9x1a.mp4"]  # atomic_path's, and write_mp4's inner one
    kept = [tmp_path / ".frames.h5.abcd.tmp", tmp_path / "masks.h5.tmp", tmp_path / ".masks.h5x.1.tmp"]
    for path in stale + kept:
        path.write_bytes(b"partial")
    assert stale_temporaries(output) == sorted(stale)
    assert sweep_stale_temporaries([output, tmp_path / "missing" / "x.h5"]) == sorted(stale)
    assert not any(p.exists() for p in stale) and all(p.exists() for p in kept) and output.read_bytes() == b"good"
    assert other.exists() is False and stale_temporaries(other) == [kept[0]]


STAGE = textwrap.dedent("""
    import sys
    from wildsmoke.io.runlog import start
    log = start(sys.argv[1], "stage")
    log.info("working: %d", sum(range(10**6)))
    if sys.argv[2] == "fails":
        raise ValueError("bad input")
""")


@pytest.mark.parametrize("ending", ["succeeds", "fails"])
def test_a_stage_log_ends_with_the_jobs_time_and_memory(tmp_path, ending):
    """The rules have no benchmark: (Snakemake forbids one with --cache); the log's last line stands in for it."""
    log = tmp_path / "logs" / "stage.log"
    done = subprocess.run(
        [sys.executable, "-c", STAGE, str(log), ending], cwd=REPO, env=dict(os.environ, PYTHONPATH=str(REPO)), capture_output=True
    )
    assert done.returncode == (0 if ending == "succeeds" else 1)
    usage = logged_usage(log)
    assert usage is not None and usage["s"] >= 0 and usage["cpu_s"] > 0 and usage["max_rss_mib"] > 1
    assert usage["threads"] == 1 and re.search(r", \d+ cores, ", usage["machine"]), usage
    assert " peak resident memory " in log.read_text().splitlines()[-1]
    assert logged_usage(tmp_path / "logs" / "other.log") is None


CHILD = textwrap.dedent("""
    import logging, sys, time
    from wildsmoke.io import runlog
    from wildsmoke.io.atomic import atomic_path
    runlog.EXIT_GRACE_S = 1.0
    runlog.end_with_parent(logging.getLogger("child"))
    if sys.argv[2] == "ignore":  # a main thread that never unwinds (as inside a long native call)
        import signal
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
    with atomic_path(sys.argv[1]) as tmp:
        tmp.write_text("half written")
        print("writing", flush=True)
        time.sleep(120)
""")
PARENT = textwrap.dedent("""
    import subprocess, sys, time
    child = subprocess.Popen([sys.executable, "-c", sys.argv[1], sys.argv[2], sys.argv[3]], stdout=subprocess.PIPE, text=True)
    assert child.stdout.readline() == "writing\\n"
    print(child.pid, flush=True)
    time.sleep(120)
""")


@pytest.mark.parametrize("main_thread", ["unwinds", "ignore"])
def test_a_script_ends_when_its_parent_is_killed_and_removes_its_temp_file(tmp_path, main_thread):
    output = tmp_path / "result.h5"
    parent = subprocess.Popen(
        [sys.executable, "-c", PARENT, CHILD, str(output), main_thread],
        cwd=REPO,
        env=dict(os.environ, PYTHONPATH=str(REPO)),
        stdout=subprocess.PIPE,
        text=True,
    )
    child = int(parent.stdout.readline())
    assert _alive(child) and len(stale_temporaries(output)) == 1
    parent.kill()
    parent.wait()
    assert _wait_gone(child), "the script outlived its parent"
    assert not output.exists()
    # unwinding removes the temp file; a hard exit leaves it for the rule's next run to sweep
    assert len(stale_temporaries(output)) == (0 if main_thread == "unwinds" else 1)


def _damaged(tmp_path, how: str):
    path = tmp_path / "smoke.h5"
    write_h5(path, {"alpha": np.random.default_rng(0).random((8, 64, 64), np.float32)}, {"stage": "extract"})
    data = bytearray(path.read_bytes())
    if how == "truncated":
        data = data[: len(data) // 2]
    elif how == "chunk bytes overwritten":
        middle = len(data) // 2
        data[middle : middle + 512] = bytes(512)
    elif how == "not HDF5":
        data = b"this is a text file\n" * 10
    elif how == "empty":
        data = b""
    path.write_bytes(bytes(data))
    return path


@pytest.mark.parametrize("how", ["truncated", "chunk bytes overwritten", "not HDF5", "empty"])
def test_a_damaged_result_is_found_and_named(tmp_path, how):
    path = _damaged(tmp_path, how)
    problem = ReadCheck(tmp_path / "record.json").problem(path)
    assert problem is not None and ("HDF5" in problem or "empty" in problem)
    if how != "empty":
        with pytest.raises(ValueError, match=f"{path}: not a readable HDF5 file .*--forcerun"):
            read_h5(path, "alpha")


def test_a_good_result_is_read_through_once_per_version(tmp_path, monkeypatch):
    path = tmp_path / "masks.h5"
    write_h5(path, {"masks": np.ones((3, 8, 8), np.float32)}, {"stage": "masks"})
    assert h5_problem(path) is None
    calls = []
    monkeypatch.setattr("wildsmoke.io.integrity.CHECKERS", {".h5": lambda p: calls.append(p)})
    record = tmp_path / "state" / "readable.json"
    assert ReadCheck(record).problem(path) is None and ReadCheck(record).problem(path) is None
    assert len(calls) == 1  # the second check (another run) found the same version in the record
    os.utime(path, ns=(time.time_ns(), time.time_ns() + 10**9))
    assert ReadCheck(record).problem(path) is None and len(calls) == 2
    assert ReadCheck(record).problem(tmp_path / "missing.h5") is None


def test_a_png_that_is_not_an_image_is_found(tmp_path):
    path = tmp_path / "reference_mask.png"
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + b"\0" * 40)
    assert png_problem(path) == "not a readable PNG image"


def _stage_processes(root, stage: str) -> list[int]:
    """Pids of the stage scripts Snakemake started in checkout ``root`` (.snakemake/scripts/tmpXXXX.{stage}.py)."""
    found = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                command = open(f"/proc/{entry}/cmdline").read()
            except OSError:
                continue
            if f"{stage}.py" in command and str(root) in command and _alive(int(entry)):
                found.append(int(entry))
    return found


def test_killing_snakemake_ends_its_stage_script_and_a_rerun_finishes(tmp_path):
    root = checkout(tmp_path / "checkout")
    target = "results/toy/background.h5"
    env = dict(os.environ, PYTHONPATH=str(root))
    command = [sys.executable, "-m", "snakemake", "--cores", "2", target, "--configfile", "config.yaml", "tests/fast.yaml"]
    workflow = subprocess.Popen(command, cwd=root, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 300
    while not (scripts := _stage_processes(root, "dehaze")) and time.monotonic() < deadline:
        assert workflow.poll() is None, "snakemake ended before the dehaze stage started"
        time.sleep(0.2)
    assert scripts, "the dehaze stage never started"
    time.sleep(2.0)  # into the fine-tuning
    workflow.send_signal(signal.SIGKILL)
    workflow.wait()
    assert all(_wait_gone(pid) for pid in scripts), "the dehaze script outlived snakemake"
    assert "the workflow that started this job" in (root / "logs" / "toy" / "dehaze.log").read_text()
    assert not [p for p in (root / "results").rglob(".*") if p.is_file()], "a temp file stayed"
    code, output = run(root, target)
    assert code != 0 and "--unlock" in output  # Snakemake's advice after a kill
    snakemake(root, target, "--unlock")
    snakemake(root, target, "--rerun-incomplete")
    assert not _stage_processes(root, "dehaze")
    with h5py.File(root / target) as f:
        assert np.isfinite(f["background"][()]).all()
