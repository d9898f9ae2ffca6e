"""A digest of the library code a stage script runs, for Snakemake params.

Snakemake tracks a rule's own code but not the modules it imports (DESIGN.md), so each
rule puts this digest into its params: editing a module reruns exactly the stages that
import it, directly or through other wildsmoke modules, and misses the between-workflow cache.
"""

import ast
import functools
import hashlib
import os
from pathlib import Path

import wildsmoke

PACKAGE = "wildsmoke"


@functools.cache
def _imported_modules(source: str) -> frozenset[str]:
    """Names of the wildsmoke modules a piece of Python source imports.

    Cached by the source text: the workflow digests every rule's script when it loads, and
    each parse of a shared module would otherwise be repeated per rule (about 3.5 s of a
    4.9 s no-op rerun); an edited file is new text, so it is parsed again.
    """
    names = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names.update(f"{node.module}.{alias.name}" for alias in node.names)
    return frozenset(n for n in names if n == PACKAGE or n.startswith(PACKAGE + "."))


def _module_file(name: str, root: Path) -> Path | None:
    """The file of wildsmoke module ``name`` under the package ``root``, if it is a module."""
    parts = name.split(".")[1:]
    if not parts:
        return root / "__init__.py"
    relative = Path(*parts)
    for candidate in (root / relative.with_suffix(".py"), root / relative / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


def library_files(script: str | os.PathLike) -> list[Path]:
    """The script and every wildsmoke file it imports, transitively, sorted."""
    root = Path(wildsmoke.__file__).resolve().parent
    seen: set[Path] = set()
    pending = [Path(script).resolve(), root / "__init__.py"]
    while pending:
        file = pending.pop()
        if file in seen:
            continue
        seen.add(file)
        for name in _imported_modules(file.read_text()):
            parts = name.split(".")
            # importing a.b.c runs a/__init__, a/b/__init__ and a/b/c
            for depth in range(1, len(parts) + 1):
                module = _module_file(".".join(parts[:depth]), root)
                if module is not None and module not in seen:
                    pending.append(module)
    return sorted(seen)


def library_digest(script: str | os.PathLike) -> str:
    """SHA-256 over the (name, content) of ``library_files(script)``; the first 16 hex digits."""
    root = Path(wildsmoke.__file__).resolve().parent
    digest = hashlib.sha256()
    for file in library_files(script):
        name = file.relative_to(root.parent) if file.is_relative_to(root.parent) else file.name
        digest.update(str(name).encode())
        digest.update(file.read_bytes())
    return digest.hexdigest()[:16]
