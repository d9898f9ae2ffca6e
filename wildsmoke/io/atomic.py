"""Atomic writes: a result appears complete under its final name or not at all."""

import contextlib
import os
import tempfile
from pathlib import Path


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike):
    """Yield a temporary path beside ``path``; rename it onto ``path`` only on success.

    A writer that fails or is killed leaves the previous ``path`` (if any) untouched.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=temporary_prefix(path), suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp's 0600 would hide results from other users
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def temporary_prefix(path: str | os.PathLike) -> str:
    """The name every temporary file of ``path`` starts with (hidden, beside it): ``.NAME.``."""
    return f".{Path(path).name}."


def stale_temporaries(path: str | os.PathLike) -> list[Path]:
    """The temporary files of ``path`` that exist now (left by a writer that was killed), in name order."""
    path = Path(path)
    if not path.parent.is_dir():
        return []
    prefix = temporary_prefix(path)
    return sorted(p for p in path.parent.iterdir() if p.name.startswith(prefix) and p.is_file())
