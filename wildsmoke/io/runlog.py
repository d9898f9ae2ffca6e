"""Per-rule start-up for the stage scripts: the log, the rule's threads, and the script's end with its workflow.

Every stage script calls :func:`start` first. It sends stderr (and so tqdm and tracebacks) to the
rule's log, sets the rule's threads in torch and OpenCV, makes the script end when the snakemake
that started it dies (a ``kill -9`` of snakemake would otherwise leave it running as an orphan
that writes its outputs later), sweeps the temporary files an interrupted earlier run of the
rule left beside its outputs, and ends the log with the job's time (from the process's start, the
imports included), memory, threads and machine (:data:`USAGE`, read back by :func:`logged_usage`).
The rules have no ``benchmark:``: Snakemake forbids one on a rule eligible for the between-workflow
cache (``--cache``), and a result taken from the cache runs no script, so its log stays empty.
"""

import atexit
import contextlib
import logging
import os
import re
import resource
import select
import signal
import sys
import threading
import time
from pathlib import Path

import tqdm

from wildsmoke.io.atomic import stale_temporaries
from wildsmoke.io.provenance import cpu_model

PARENT_POLL_S = 0.5  # where pidfd is missing: how often the script checks that its snakemake still runs
EXIT_GRACE_S = 10.0  # after the workflow died: time for the main thread to unwind (temp files removed) before a hard exit
SIGTERM_STATUS = 128 + signal.SIGTERM  # the shell's status for a process ended by SIGTERM
USAGE = "ran %.2f s wall, %.2f s CPU on %d threads; peak resident memory %.1f MiB; machine: %s"  # the log's last line
USAGE_LINE = re.compile(
    r"ran (?P<s>[0-9.]+) s wall, (?P<cpu_s>[0-9.]+) s CPU on (?P<threads>[0-9]+) threads; "
    r"peak resident memory (?P<max_rss_mib>[0-9.]+) MiB; machine: (?P<machine>.+)$",
    re.MULTILINE,
)


def start(log_path: str | os.PathLike, stage: str, outputs=(), threads: int = 1) -> logging.Logger:
    """Start a stage script: its log, its rule's ``threads``, its end with the workflow, a sweep of ``outputs``' stale temp files.

    A ValueError (bad input: the message names the file and what was expected) ends the
    script with that one line, on the terminal and in the log; other errors keep their traceback.
    """
    os.makedirs(os.path.dirname(os.path.abspath(log_path)), exist_ok=True)
    terminal = sys.stderr
    sys.stderr = open(log_path, "w", buffering=1)
    logging.basicConfig(stream=sys.stderr, level=logging.INFO, format="%(asctime)s %(name)s %(message)s", force=True)
    log = logging.getLogger(f"wildsmoke.{stage}")

    def report(kind, error, trace):
        if issubclass(kind, ValueError):
            line = f"wildsmoke {stage}: error: {error}\n"
            sys.stderr.write(line)
            terminal.write(line)
            return  # the interpreter still exits with status 1
        sys.__excepthook__(kind, error, trace)

    sys.excepthook = report
    set_threads(threads)
    began = time.perf_counter() - process_age_s()  # the process's start, so the imports count as they do in CPU time

    def finish():  # atexit runs it before logging's own handler (registered at import, earlier) closes the log
        wall, cpu, peak = usage(began)
        log.info(USAGE, wall, cpu, threads, peak, machine())

    atexit.register(finish)
    end_with_parent(log)
    for stale in sweep_stale_temporaries(outputs):
        log.info("removed %s, left by an interrupted run", stale)
    return log


def process_age_s() -> float:
    """Seconds since this process started (Linux: /proc, to the clock tick); 0 where /proc is missing."""
    try:
        start_ticks = float(Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()[19])  # field 22, starttime
        uptime_s = float(Path("/proc/uptime").read_text().split()[0])
    except (OSError, IndexError, ValueError):
        return 0.0
    return max(0.0, uptime_s - start_ticks / os.sysconf("SC_CLK_TCK"))


def usage(began: float) -> tuple[float, float, float]:
    """Wall seconds since ``began`` (``time.perf_counter``: the process's start); CPU seconds and peak resident MiB of
    this process and the children it waited for (the VDB writer): their sum, and the larger peak."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime
    return time.perf_counter() - began, cpu, max(own.ru_maxrss, children.ru_maxrss) / 1024.0  # ru_maxrss: KiB on Linux


def machine() -> str:
    """The machine in words: CPU model, its cores, and its GPU (:func:`gpu_name`)."""
    return f"{cpu_model()}, {os.cpu_count()} cores, {gpu_name()}"


def gpu_name() -> str:
    """The GPU as torch names it where the stage runs torch, else as the NVIDIA driver lists it; "no GPU" where neither
    sees one. A stage without torch does not import it for this (1.5 s)."""
    torch = sys.modules.get("torch")
    if torch is not None:
        try:
            return torch.cuda.get_device_name(0) if torch.cuda.is_available() else "no GPU"
        except RuntimeError:  # a driver that answers is_available but not the name: the usage line must still be written
            return "a GPU torch cannot name"
    for information in sorted(Path("/proc/driver/nvidia/gpus").glob("*/information")):
        with contextlib.suppress(OSError):
            for line in information.read_text().splitlines():
                key, _, value = line.partition(":")
                if key.strip() == "Model" and value.strip():
                    return value.strip()
    return "no GPU"


def logged_usage(log_path: str | os.PathLike) -> dict | None:
    """``{"s", "cpu_s", "threads", "max_rss_mib", "machine"}`` from a stage log's :data:`USAGE` line; None where it has
    none (not run, cut short, or taken from the between-workflow cache)."""
    path = Path(log_path)
    found = list(USAGE_LINE.finditer(path.read_text())) if path.is_file() else []
    if not found:
        return None
    fields = found[-1].groupdict()
    return {
        "s": float(fields["s"]),
        "cpu_s": float(fields["cpu_s"]),
        "threads": int(fields["threads"]),
        "max_rss_mib": float(fields["max_rss_mib"]),
        "machine": fields["machine"].strip(),
    }


def end_with_parent(log: logging.Logger) -> None:
    """End this process (as SIGTERM does, unwinding so atomic writes remove their temp files) when its parent dies.

    The parent is the snakemake that runs the rule: Snakemake execs the script directly. A
    daemon thread waits on the parent (a pidfd on Linux >= 5.3, else polling); when it is gone
    the thread sends SIGTERM to this process, whose handler raises SystemExit in the main
    thread, and exits hard if the main thread has not unwound within EXIT_GRACE_S (it may be
    inside a long native call). prctl's PR_SET_PDEATHSIG is not used: it fires when the
    parent *thread* that started the script ends, and Snakemake starts jobs from worker threads.
    """
    parent = os.getppid()

    def stop(signum, frame):
        raise SystemExit(SIGTERM_STATUS)

    signal.signal(signal.SIGTERM, stop)
    if parent == 1:  # already orphaned (re-parented to init) before we got here
        log.error("the workflow that started this job has ended; stopping")
        raise SystemExit(SIGTERM_STATUS)

    def watch():
        wait_for_exit(parent)
        log.error("the workflow that started this job (pid %d) has ended; stopping", parent)
        os.kill(os.getpid(), signal.SIGTERM)
        threading.Event().wait(EXIT_GRACE_S)
        os._exit(SIGTERM_STATUS)

    threading.Thread(target=watch, name="end-with-parent", daemon=True).start()


def wait_for_exit(pid: int) -> None:
    """Block until process ``pid`` has exited (it is gone or a zombie)."""
    try:
        handle = os.pidfd_open(pid)
    except (AttributeError, OSError):  # no pidfd (old kernel, not Linux): poll
        while _running(pid):
            threading.Event().wait(PARENT_POLL_S)
        return
    poller = select.poll()
    poller.register(handle, select.POLLIN)
    poller.poll()  # readable once the process has exited
    os.close(handle)


def _running(pid: int) -> bool:
    """Whether ``pid`` exists and is not a zombie (an exited process its own parent has not reaped yet)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return True  # no /proc: kill(0) said it exists
    return state != "Z"


def sweep_stale_temporaries(outputs) -> list[Path]:
    """Remove the temp files an interrupted write of ``outputs`` left behind (see wildsmoke.io.atomic); return them.

    Snakemake runs one job per output at a time, so a temp file of one of this job's outputs
    that exists now was left by an earlier run that was killed mid-write.
    """
    removed = []
    for output in outputs:
        for stale in stale_temporaries(output):
            stale.unlink(missing_ok=True)
            removed.append(stale)
    return removed


def progress(total: int, description: str) -> tqdm.tqdm:
    """A progress bar on the log (stderr), updated at most every 2 s."""
    return tqdm.tqdm(total=total, desc=description, file=sys.stderr, mininterval=2.0)


def progress_bars(total: int):
    """``bars(description)``: a context manager yielding the ``update(n)`` of a :func:`progress` bar of ``total``."""

    @contextlib.contextmanager
    def bars(description: str):
        with progress(total, description) as shown:
            yield shown.update

    return bars


def set_threads(threads: int) -> None:
    """Use exactly the rule's threads in torch and OpenCV (oversubscription is the main slowdown).

    Torch is set up where the stage has loaded it (its library modules import it at their top,
    before :func:`start`); a stage without torch does not import it (1.5 s of every small job's
    time), and a torch imported later still starts on these threads (``OMP_NUM_THREADS``).
    Torch runs its deterministic algorithms: the one nondeterministic op the stages use, the
    accumulating ``index_put`` (the backward of gathering PBF neighbours), sums in a run-dependent
    order on several threads, and its deterministic form makes the particle stages' bits the same
    on any number of threads (tests/test_particles.py). ``warn_only``: an op without such a form
    (some on CUDA) warns instead of stopping the stage. The flag is set in torch's core alone:
    ``torch.use_deterministic_algorithms`` also sets it for ``torch.compile``, which no stage uses,
    and imports the compiler for that (another 1.5 s). cuBLAS is deterministic only with a fixed
    workspace, set here before CUDA starts (PyTorch's reproducibility notes; untested without a GPU).
    """
    count = max(1, threads)
    os.environ["OMP_NUM_THREADS"] = str(count)
    os.environ.setdefault("CUBLAS_WORKSPACE_CONFIG", ":4096:8")
    import cv2

    cv2.setNumThreads(count)
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(count)
        torch._C._set_deterministic_algorithms(True, warn_only=True)
