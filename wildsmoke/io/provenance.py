"""Provenance carried by every stage output: stage, parameters, input hashes, versions."""

import datetime
import hashlib
import json
import os
import platform
import subprocess
from pathlib import Path

import wildsmoke

HASH_CHUNK_BYTES = 1 << 20
GIT_TIMEOUT_S = 10  # a report's commit comes from git; a hung git leaves it "unknown"


def file_sha256(path: str | os.PathLike) -> str:
    """Hex SHA-256 of a file's content, or of a folder's sorted (name, content) pairs."""
    path = Path(path)
    digest = hashlib.sha256()
    files = sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path]
    for file in files:
        if path.is_dir():
            digest.update(str(file.relative_to(path)).encode())
        with open(file, "rb") as handle:
            while chunk := handle.read(HASH_CHUNK_BYTES):
                digest.update(chunk)
    return digest.hexdigest()


def make_provenance(stage: str, params: dict, inputs: dict[str, str | os.PathLike], device: str | None = None) -> dict:
    """Provenance record: ``inputs`` maps input names to paths, recorded by content hash; ``device`` (stages that
    run on CUDA when present: wildsmoke.core.device.device_name) where the work ran."""
    record = {
        "stage": stage,
        "params": params,
        "inputs": {name: {"path": str(p), "sha256": file_sha256(p)} for name, p in inputs.items()},
        "wildsmoke_version": wildsmoke.__version__,
    }
    if device is not None:
        record["device"] = device
    return record


def dumps(provenance: dict) -> str:
    """Provenance as canonical JSON text."""
    return json.dumps(provenance, sort_keys=True, default=str)


def cpu_model() -> str:
    """The CPU's model name (/proc/cpuinfo; elsewhere the platform's word for it)."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:  # no /proc (not Linux)
        text = ""
    names = [line.split(":", 1)[1].strip() for line in text.splitlines() if line.startswith("model name")]
    return names[0] if names else platform.processor() or platform.machine() or "unknown CPU"


def measurement_origin(repo: str | os.PathLike) -> dict[str, str]:
    """Where a measurement was made, for the head of a report: the checkout's commit, the machine, the date.

    ``{"commit": short hash of HEAD in ``repo`` (``"unknown"`` without git), "machine": CPU model,
    cores and platform, "date": UTC, to the minute}``.
    """
    try:
        done = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=repo, capture_output=True, text=True, timeout=GIT_TIMEOUT_S
        )
        commit = done.stdout.strip() if done.returncode == 0 else ""
    except (OSError, subprocess.TimeoutExpired):
        commit = ""
    return {
        "commit": commit or "unknown",
        "machine": f"{cpu_model()}, {os.cpu_count()} cores, {platform.platform()}",
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
    }
