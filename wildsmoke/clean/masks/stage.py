"""The masks stage's whole decision: a clip's masks (imported, or propagated and completed), smoothed, and its smoke type.

Pure numpy / OpenCV: the caller reads the frames, the reference mask, imported masks and the
geometry stage's cameras and depth (``geometry.h5``), and writes the result.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from typing import Callable

import numpy as np

from wildsmoke.clean.annotate import fit_reference_mask
from wildsmoke.clean.masks.complete import classify_smoke_type, masks_from_reference, smoke_visibility
from wildsmoke.clean.masks.propagate import MaskConfig, smooth_boundary


@dataclass(frozen=True)
class StageMasks:
    """masks (T,H,W) float32 f_g-smoothed in [0,1]; smoke_type "light" | "dense" and its source
    ("auto": decided here, "scene": declared); visibility in [0,1] (:func:`smoke_visibility`);
    backend "import" | "builtin"; lines for the log."""

    masks: np.ndarray
    smoke_type: str
    smoke_type_source: str
    visibility: float
    backend: str
    lines: list[str]


def stage_masks(
    frames: np.ndarray,
    reference: np.ndarray,
    reference_index: int,
    config: MaskConfig,
    smoke: str,
    imported: list[np.ndarray] | None = None,
    source_size: tuple[int, int] | None = None,
    imported_from: str = "imported masks",
    geometry: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    progress: Callable[[str], contextlib.AbstractContextManager] | None = None,
    workers: int = 1,
) -> StageMasks:
    """The masks stage: import or propagate, smooth, decide the smoke type.

    frames (T,H,W,3) RGB in [0,1]; reference (H,W) bool, the mask of frame ``reference_index``;
    smoke "light" | "dense" | "auto" (decided from the masks). ``imported``: T (h,w) bool masks of
    the source (``source_size`` (H,W)) or working size, checked and resized (errors name
    ``imported_from``); else the masks are propagated from ``reference`` and, with ``geometry``
    (c2w (T,4,4) OpenGL, K (T,3,3) px, depth (T,H,W) along the view axis, NaN where not
    measured: ``geometry.h5``), completed by it (:func:`masks_from_reference`, on ``workers`` threads).
    """
    working = frames.shape[1:3]
    if imported is not None:
        backend = "import"
        masks = np.stack(
            [  # imported masks may cover the whole frame (smoke filling the view)
                fit_reference_mask(m, source_size, working, f"{imported_from} (mask {t})", max_fraction=None)
                if m.any()
                else np.zeros(working, bool)
                for t, m in enumerate(imported)
            ]
        )
        lines = [f"imported {len(masks)} masks from {imported_from}"]
    else:
        backend = "builtin"
        masks, lines = masks_from_reference(frames, reference, reference_index, config, geometry, progress, workers)
    soft = smooth_boundary(masks, config.smoothing_sigma)
    visibility = smoke_visibility(frames, masks)
    smoke_type = classify_smoke_type(frames, masks, config) if smoke == "auto" else smoke
    source = "auto" if smoke == "auto" else "scene"
    lines.append(
        f"backend {backend}; smoke visibility {visibility:.3f}; smoke type {smoke_type} "
        f"({'decided' if smoke == 'auto' else 'declared'})"
    )
    return StageMasks(soft, smoke_type, source, visibility, backend, lines)
