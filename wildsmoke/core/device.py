"""Where torch work runs: CUDA when torch sees a GPU, else the CPU (the same code either way), and on how many threads."""

import contextlib
from collections.abc import Iterator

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


@contextlib.contextmanager
def torch_threads(count: int) -> Iterator[None]:
    """Run the block on ``count`` torch intra-op threads, restoring the caller's setting after."""
    before = torch.get_num_threads()
    torch.set_num_threads(max(1, count))
    try:
        yield
    finally:
        torch.set_num_threads(before)
