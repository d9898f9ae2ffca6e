"""One taichi runtime per process, on the rule's threads (taichi ignores OMP_NUM_THREADS).

taichi 1.7 segfaults when a field made before a second ``ti.init`` is touched, so every module
calls :func:`init` (idempotent) and its kernels take ``ti.types.ndarray`` arguments (torch
tensors or numpy arrays) instead of module-level fields.
"""

import os

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")  # taichi looks for a newer version at import

import taichi as ti  # noqa: E402

_STATE: dict = {"arch": None, "threads": None}


def init(threads: int = 1) -> str:
    """Start taichi once: CUDA when torch sees a GPU, else the CPU on ``threads`` threads.

    Returns the arch name ("cuda" or "cpu"). Later calls return the running arch unchanged.
    """
    if _STATE["arch"] is None:
        import torch

        use_cuda = torch.cuda.is_available()
        ti.init(
            arch=ti.cuda if use_cuda else ti.cpu,
            cpu_max_num_threads=max(1, int(threads)),
            default_fp=ti.f32,
            log_level=ti.WARN,
            offline_cache=True,
        )
        _STATE.update(arch="cuda" if use_cuda else "cpu", threads=max(1, int(threads)))
    return _STATE["arch"]
