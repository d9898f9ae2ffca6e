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


def _walk(files: list[Path], root: Path, skip: tuple[str, ...]) -> set[Path]:
    """``files`` and every wildsmoke file they import, transitively, except the modules in ``skip``."""
    seen: set[Path] = set()
    pending = list(files)
    while pending:
        file = pending.pop()
        if file in seen:
            continue
        seen.add(file)
        for name in _imported_modules(file.read_text()):
            if any(name == s or name.startswith(s + ".") for s in skip):
                continue
            parts = name.split(".")
            # importing a.b.c runs a/__init__, a/b/__init__ and a/b/c
            for depth in range(1, len(parts) + 1):
                module = _module_file(".".join(parts[:depth]), root)
                if module is not None and module not in seen:
                    pending.append(module)
    return seen


def library_files(script: str | os.PathLike, skip: tuple[str, ...] = (), also: tuple[str, ...] = ()) -> list[Path]:
    """The script and every wildsmoke file it imports, transitively, sorted.

    For a script that imports code a given scene never runs (the cameras stage's other backends,
    rules/common.smk): the modules in ``skip`` are not followed, and those in ``also`` are
    followed whole, wherever the first walk stopped.
    """
    root = Path(wildsmoke.__file__).resolve().parent
    files = _walk([Path(script).resolve(), root / "__init__.py"], root, skip)
    return sorted(files | _walk([_module_file(name, root) for name in also], root, ()))


def library_digest(script: str | os.PathLike, skip: tuple[str, ...] = (), also: tuple[str, ...] = ()) -> str:
    """SHA-256 over the (name, content) of ``library_files(script, skip, also)``; the first 16 hex digits."""
    root = Path(wildsmoke.__file__).resolve().parent
    digest = hashlib.sha256()
    for file in library_files(script, skip, also):
        name = file.relative_to(root.parent) if file.is_relative_to(root.parent) else file.name
        digest.update(str(name).encode())
        digest.update(file.read_bytes())
    return digest.hexdigest()[:16]
