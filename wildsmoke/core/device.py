"""Where torch work runs: CUDA when torch sees a GPU, else the CPU (the same code either way)."""

import torch


def compute_device() -> torch.device:
    """``cuda`` (torch's current GPU) when torch sees one, else ``cpu``."""
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


def device_name(device: torch.device) -> str:
    """The device in words for logs and provenance: ``cpu``, or ``cuda (GPU model)``."""
    if device.type != "cuda":
        return device.type
    try:
        return f"cuda ({torch.cuda.get_device_name(device)})"
    except RuntimeError:  # a driver that answers is_available but not the name
        return "cuda (a GPU torch cannot name)"
