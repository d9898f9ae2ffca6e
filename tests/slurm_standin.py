#!/usr/bin/env python3
"""A stand-in for SLURM's commands, for the SLURM profile's test: linked as sbatch, srun, sacct, squeue, sinfo,
scontrol, sacctmgr and sshare into a folder put first on PATH.

``sbatch`` records its arguments as one JSON line in $SLURM_STANDIN_LOG, runs the job (its --wrap
command, or the script it names or reads) right away on this machine, records the exit status
beside the log and prints the job id (``--parsable``). ``sacct`` and ``squeue`` report every
recorded job as COMPLETED or FAILED; ``srun`` runs its command; the others answer what the
executor plugin asks (one account, one partition, MinJobAge).
"""

import fcntl
import json
import os
import shlex
import subprocess
import sys
from pathlib import Path

LOG = Path(os.environ.get("SLURM_STANDIN_LOG", "slurm_standin.jsonl"))


def submitted() -> list[dict]:
    """Every recorded submission (read under a shared lock: sbatch may be appending)."""
    if not LOG.exists():
        return []
    with LOG.open() as log:
        fcntl.flock(log, fcntl.LOCK_SH)
        return [json.loads(line) for line in log.read().splitlines()]


def states() -> list[str]:
    """``id|STATE`` of each recorded job."""
    lines = []
    for job in submitted():
        status = LOG.with_name(f"{LOG.name}.{job['id']}.status")
        state = "RUNNING" if not status.exists() else "COMPLETED" if status.read_text().strip() == "0" else "FAILED"
        lines.append(f"{job['id']}|{state}")
    return lines


def sbatch(args: list[str]) -> int:
    wrap = next((a.split("=", 1)[1] for a in args if a.startswith("--wrap=")), None)
    script = sys.stdin.read() if args and args[-1] == "/dev/stdin" else None
    with LOG.open("a") as out:  # the plugin submits from several threads: one id each, under a lock
        fcntl.flock(out, fcntl.LOCK_EX)
        job_id = str(sum(1 for _ in LOG.open()) + 1)
        out.write(json.dumps({"id": job_id, "args": args, "cwd": os.getcwd()}) + "\n")
    command = ["sh", "-c", wrap] if wrap is not None else ["sh", "-c", script or Path(args[-1]).read_text()]
    env = dict(os.environ, SLURM_JOB_ID=job_id, SLURM_CPUS_PER_TASK=option(args, "--cpus-per-task") or "1")
    with LOG.with_name(f"{LOG.name}.{job_id}.out").open("w") as output:
        code = subprocess.call(command, env=env, stdout=output, stderr=subprocess.STDOUT)
    LOG.with_name(f"{LOG.name}.{job_id}.status").write_text(str(code))
    print(job_id)
    return 0


def option(args: list[str], name: str) -> str | None:
    """The value of ``--name=value`` or ``--name value`` in ``args``."""
    for i, arg in enumerate(args):
        if arg.startswith(name + "="):
            return arg.split("=", 1)[1]
        if arg == name:
            return args[i + 1] if i + 1 < len(args) else None
    return None


def srun(args: list[str]) -> int:
    while args and args[0].startswith("-"):
        args = args[1:]
    if not args or args == ["/dev/stdin"]:
        return subprocess.call(["sh", "-c", sys.stdin.read()])
    return subprocess.call(args if len(args) > 1 else ["sh", "-c", args[0]])


def main() -> int:
    tool, args = Path(sys.argv[0]).name, sys.argv[1:]
    if tool == "sbatch":
        return sbatch(args)
    if tool == "srun":
        return srun(args)
    if tool in ("sacct", "squeue"):
        print("\n".join(states()))
    elif tool == "sinfo":
        print("PARTITION\nstandin*")
    elif tool == "scontrol":
        print("MinJobAge = 300 sec\nMaxArraySize = 1001" if "config" in args else "")
    elif tool in ("sacctmgr", "sshare"):
        print("standin_account")
    else:
        print(f"slurm_standin: {tool} {shlex.join(args)} not understood", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
