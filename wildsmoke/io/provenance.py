"""Provenance carried by every stage output: stage, parameters, input hashes, versions."""

import hashlib
import json
import os
from pathlib import Path

import wildsmoke

HASH_CHUNK_BYTES = 1 << 20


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


def make_provenance(stage: str, params: dict, inputs: dict[str, str | os.PathLike]) -> dict:
    """Provenance record: ``inputs`` maps input names to paths, recorded by content hash."""
    return {
        "stage": stage,
        "params": params,
        "inputs": {name: {"path": str(p), "sha256": file_sha256(p)} for name, p in inputs.items()},
        "wildsmoke_version": wildsmoke.__version__,
    }


def dumps(provenance: dict) -> str:
    """Provenance as canonical JSON text."""
    return json.dumps(provenance, sort_keys=True, default=str)
