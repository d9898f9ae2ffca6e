"""Torch checkpoint files: reading the official DehazeFormer weights (``dehaze: {weights: ...}``), writing the fine-tuned one."""

import os
import pickle
import re
from pathlib import Path

import torch

from wildsmoke.io.atomic import atomic_path

ZIP_SIGNATURE = b"PK\x03\x04"  # torch.save's format since torch 1.6
PICKLE_PROTOCOL_2 = b"\x80"  # legacy torch files are pickles, protocol 2 or later
TORCH_SIGNATURES = (ZIP_SIGNATURE, PICKLE_PROTOCOL_2)


def _first_line(error: Exception) -> str:
    """The first sentence of an error's first line (torch's run on for a paragraph)."""
    text = str(error).strip()
    return text.splitlines()[0].split(". ")[0].rstrip(".") if text else type(error).__name__


def read_torch_checkpoint(path: str | os.PathLike) -> object:
    """``torch.load(path, map_location='cpu', weights_only=True)``, with one-line errors naming the file.

    Refuses a missing or empty file, a file torch cannot read (not a torch file, truncated)
    and one holding objects other than tensors and plain containers (weights_only).
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: {'a folder' if path.exists() else 'no such file'}: expected a torch checkpoint (.pth)")
    if path.stat().st_size == 0:
        raise ValueError(f"{path}: empty file (0 bytes): expected a torch checkpoint (.pth)")
    with open(path, "rb") as handle:
        head = handle.read(4)
    if not head.startswith(TORCH_SIGNATURES):
        raise ValueError(
            f"{path}: not a torch checkpoint (starts with {head!r}, expected a zip archive {ZIP_SIGNATURE!r} "
            "as torch.save writes, or a legacy pickle)"
        )
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as error:
        refused = re.search(r"Unsupported global: GLOBAL (\S+)", str(error))
        if refused:
            raise ValueError(
                f"{path}: holds a {refused.group(1)} object, which weights_only loading refuses: "
                "expected only tensors in plain containers (a state dict)"
            ) from None
        raise ValueError(
            f"{path}: cannot read as a torch checkpoint (truncated or not a torch file: "
            f"{_first_line(error)}): expected a file written by torch.save"
        ) from None
    except Exception as error:  # zip and pickle errors of a truncated or foreign file
        raise ValueError(
            f"{path}: cannot read as a torch checkpoint (truncated or not a torch file: "
            f"{type(error).__name__}: {_first_line(error)}): expected a file written by torch.save"
        ) from None


def load_dehaze_weights(model: torch.nn.Module, path: str | os.PathLike) -> None:
    """Read the official DehazeFormer checkpoint at ``path`` into ``model``, checked first.

    Errors (not a torch file, wrong keys or shapes, non-finite tensors:
    :func:`wildsmoke.clean.dehaze.network.load_official_weights`) name the file; the model is untouched then.
    """
    from wildsmoke.clean.dehaze.network import load_official_weights

    raw = read_torch_checkpoint(path)
    try:
        load_official_weights(model, raw)
    except ValueError as error:
        raise ValueError(f"{path}: {error}") from None


def write_dehaze_model(path: str | os.PathLike, model: torch.nn.Module, provenance: dict, losses: list[float]) -> None:
    """The fine-tuned network, atomically: ``{"state_dict", "provenance", "losses"}`` by torch.save."""
    with atomic_path(path) as tmp:
        torch.save({"state_dict": model.state_dict(), "provenance": provenance, "losses": losses}, tmp)
