"""Masks finished with the cameras' depth: the smoke-type decision, mask completion, change evidence.

Where DUSt3R's depth shows the background behind a pixel in other frames, a pixel whose colour
departs from it is smoke the propagation missed (``complete_masks``), and the distance is the
change evidence for a second propagation (``change_evidence``). ``masks_from_reference`` is the
masks stage's whole sequence. Pure numpy / OpenCV.
"""

from __future__ import annotations

import contextlib
from typing import Callable

import cv2
import numpy as np

from wildsmoke.clean.extract import fit_smoke_grey, light_smoke
from wildsmoke.clean.masks.propagate import (
    VISIBILITY_CORE_FRACTION,
    VISIBILITY_RING_PX,
    MaskConfig,
    blur,
    propagate_masks,
    smooth_boundary,
)
from wildsmoke.clean.reveal import reveal_by_depth, smoke_free
from wildsmoke.core.imaging import disk

# Floor for the background contrast in ``smoke_visibility``: frames whose ring around the
# mask has less band-pass contrast than this (flat or black background) carry no
# information about visibility and are skipped.
EPS_CONTRAST = 1e-4

# Band-pass (difference of Gaussians, pixels of the frames) used by ``smoke_visibility``: the
# finest scales, where background texture has energy and a volumetric smoke layer has little.
VISIBILITY_DOG_SIGMAS_PX = (0.7, 1.5)

# Fewest pixels in the smoke core and in the background ring for a frame to count.
VISIBILITY_MIN_PIXELS = 16

# The background ring starts this far outside the mask, past the mask's soft edge.
VISIBILITY_RING_GAP_PX = 2

# Completion: the masks grow by this (px) before their complement serves as smoke-free background
# (dehaze's clean_margin_px default), and the opacity is fitted as extract's defaults fit it.
COMPLETE_CLEAN_MARGIN_PX = 3

COMPLETE_COLOUR_PRIOR = 1.0

COMPLETE_WINDOW_SIGMA_PX = 1.0

# Change evidence: the background's own change level is measured this far (px) from the masks,
# and colour distances are floored here (about 1/4 grey level): log stays finite on exact matches.
# A change below CHANGE_MIN_NEUTRAL (two grey levels of an 8-bit video) is never evidence of smoke,
# however still the background (a static camera over a lossless clip measures a level of 0).
CHANGE_NOISE_GAP_PX = 8

CHANGE_MIN_PIXELS = 16  # fewest such pixels for a frame's own level; else the clip's median level

CHANGE_FLOOR = 1e-3

CHANGE_MIN_NEUTRAL = 2.0 / 255.0


def smoke_visibility(
    frames: np.ndarray, masks: np.ndarray, core_fraction: float = VISIBILITY_CORE_FRACTION, ring_px: int = VISIBILITY_RING_PX
) -> float:
    """How visible the background is through the smoke, in [0, 1].

    Contrast attenuation: the median band-pass (difference-of-Gaussians) contrast of the grey
    image in the smoke core (the ``core_fraction`` of mask pixels deepest inside it) divided by
    the same in a ring ``ring_px`` wide just outside the mask; the median over frames.
    Translucent smoke of opacity a scales the background's texture by (1 - a), so this
    estimates the core's transmittance. 0: no background structure shows through (dense
    smoke); 1: the core is as textured as the surrounding background (clipped at 1). Frames
    without enough core or ring pixels, or with a flat ring, are skipped; with none left the
    result is 1 (no evidence of occlusion).

    frames (T,H,W,3) float in [0,1]; masks (T,H,W) bool.
    """
    frames = np.asarray(frames, np.float32)
    masks = np.asarray(masks, bool)
    s1, s2 = VISIBILITY_DOG_SIGMAS_PX
    ratios = []
    for img, m in zip(frames, masks):
        if not m.any() or m.all():
            continue
        depth = cv2.distanceTransform(m.astype(np.uint8), cv2.DIST_L2, 3)
        core = m & (depth >= np.quantile(depth[m], core_fraction))
        m8 = m.astype(np.uint8)
        ring = cv2.dilate(m8, disk(ring_px)).astype(bool) & ~cv2.dilate(m8, disk(VISIBILITY_RING_GAP_PX)).astype(bool)
        if core.sum() < VISIBILITY_MIN_PIXELS or ring.sum() < VISIBILITY_MIN_PIXELS:
            continue
        gray = np.ascontiguousarray(img.mean(axis=2))
        dog = np.abs(blur(gray, s1) - blur(gray, s2))
        ring_contrast = float(np.median(dog[ring]))
        if ring_contrast < EPS_CONTRAST:
            continue
        ratios.append(float(np.median(dog[core])) / ring_contrast)
    if not ratios:
        return 1.0
    return float(np.clip(np.median(ratios), 0.0, 1.0))


def classify_smoke_type(frames: np.ndarray, masks: np.ndarray, config: MaskConfig) -> str:
    """ "dense" if ``smoke_visibility`` is below ``config.visibility_threshold``, else "light"."""
    v = smoke_visibility(frames, masks, config.visibility_core_fraction, config.visibility_ring_px)
    return "dense" if v < config.visibility_threshold else "light"


def _seen_elsewhere(
    frames: np.ndarray,
    soft: np.ndarray,
    c2w: np.ndarray,
    k: np.ndarray,
    depth: np.ndarray,
    config: MaskConfig,
    workers: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Every pixel's background as other frames show it smoke-free (outside the soft masks grown by
    COMPLETE_CLEAN_MARGIN_PX), by depth on ``workers`` threads: ``reveal.reveal_by_depth``'s (revealed (T,H,W,3),
    found (T,H,W))."""
    clean = smoke_free(soft, COMPLETE_CLEAN_MARGIN_PX)
    return reveal_by_depth(
        frames, clean, c2w, k, depth, config.complete_window, targets=np.ones(soft.shape, bool), workers=workers
    )


def complete_masks(
    frames: np.ndarray,
    masks: np.ndarray,
    reference_index: int,
    c2w: np.ndarray,
    k: np.ndarray,
    depth: np.ndarray,
    config: MaskConfig,
    workers: int = 1,
) -> tuple[np.ndarray, str]:
    """Add the faint smoke next to the masks that the background seen in other frames reveals (module docs).

    frames (T,H,W,3) RGB in [0,1]; masks (T,H,W) bool; OpenGL cameras ``c2w (T,4,4)``, ``k (T,3,3)``
    px and ``depth (T,H,W)`` (world units, NaN where not measured) as the geometry stage
    gives them (``geometry.h5``, :func:`wildsmoke.cameras.pointmaps.dust3r_geometry`). The
    reference frame's mask is kept as annotated. Returns the completed masks
    (T,H,W) bool and a line for the log; the masks are returned unchanged when the completion is
    off or the background is too uniform in colour to fit the smoke's grey. ``workers``: threads of
    the depth reveal (the same masks on any number).
    """
    masks = np.asarray(masks, bool)
    if config.complete_reach_px == 0:
        return masks, "completion off"
    soft = smooth_boundary(masks, config.smoothing_sigma)
    revealed, found = _seen_elsewhere(frames, soft, c2w, k, depth, config, workers)
    background = np.where(found[..., None], revealed, frames)
    grey = fit_smoke_grey(frames, background, soft, COMPLETE_WINDOW_SIGMA_PX)
    if grey is None:
        return masks, "completion skipped: the background is too uniform in colour to fit the smoke's grey"
    _, opacity = light_smoke(
        frames, background, grey, np.ones(masks.shape, np.float32), COMPLETE_COLOUR_PRIOR, COMPLETE_WINDOW_SIGMA_PX
    )
    reach = disk(config.complete_reach_px)
    completed = masks.copy()
    for t in range(len(masks)):
        if t == reference_index:
            continue
        smoothed = blur(opacity[t], config.complete_sigma_px) if config.complete_sigma_px > 0 else opacity[t]
        near = cv2.dilate(masks[t].astype(np.uint8), reach).astype(bool)
        completed[t] |= near & found[t] & (smoothed > config.complete_opacity)
    added = int((completed & ~masks).sum())
    return (
        completed,
        f"completion added {added} px ({100.0 * added / max(int(masks.sum()), 1):.1f}% of the masks' area; "
        f"smoke grey {grey:.3f})",
    )


def change_evidence(
    frames: np.ndarray,
    masks: np.ndarray,
    c2w: np.ndarray,
    k: np.ndarray,
    depth: np.ndarray,
    config: MaskConfig,
    workers: int = 1,
) -> tuple[np.ndarray, str]:
    """Evidence of smoke from how far each pixel strays from the background other frames show there.

    Smoke over a background of its own grey (a pale wall) hardly changes a pixel's colour, so the
    classifier loses it; but the same 3D point seen smoke-free in another frame (found by DUSt3R's
    depth, ``reveal.reveal_by_depth``, with ``masks`` saying where the smoke is) shows the change.
    Per frame, the colour distance ``d = |blur(I - B)|`` (RGB, Gaussian ``change_sigma_px``) is
    compared with its level ``n`` on the found pixels away from the masks (misregistration and
    noise): the evidence is ``change_gain * log(d / (change_ratio * n))``, positive where the change
    exceeds ``change_ratio`` times the background's own, and 0 where no other frame shows the
    background. frames (T,H,W,3); masks (T,H,W) bool; cameras as ``complete_masks``. Returns
    (evidence (T,H,W) float32, a line for the log). The evidence is not clipped here: from about
    ``-2 change_gain`` (an exact match) up, it is added to the classifier's before the filter's
    dead zone and clip, so a pixel whose background is seen unchanged elsewhere outvotes it.
    ``workers``: :func:`complete_masks`'.
    """
    masks = np.asarray(masks, bool)
    revealed, found = _seen_elsewhere(frames, smooth_boundary(masks, config.smoothing_sigma), c2w, k, depth, config, workers)
    far = disk(CHANGE_NOISE_GAP_PX)
    distance = np.zeros(masks.shape, np.float32)
    levels = np.full(len(frames), np.nan)
    for t in range(len(frames)):
        residual = np.ascontiguousarray(frames[t] - revealed[t], np.float32)
        if config.change_sigma_px > 0:
            residual = blur(residual, config.change_sigma_px)
        distance[t] = np.sqrt((residual**2).sum(axis=-1))
        away = found[t] & ~cv2.dilate(masks[t].astype(np.uint8), far).astype(bool)
        if away.sum() >= CHANGE_MIN_PIXELS:
            levels[t] = np.median(distance[t][away])
    known = np.isfinite(levels)
    if not known.any():
        return np.zeros(masks.shape, np.float32), "change evidence off: no frame shows background away from the smoke"
    levels[~known] = np.median(levels[known])  # frames without such pixels take the clip's level
    neutral = np.maximum(config.change_ratio * levels, CHANGE_MIN_NEUTRAL)[:, None, None]
    evidence = config.change_gain * np.log((distance + CHANGE_FLOOR) / neutral)
    evidence = np.where(found, evidence, 0.0).astype(np.float32)
    return evidence, (
        f"change evidence on {100.0 * found.mean():.1f}% of the pixels; background level median {np.median(levels):.4f}"
    )


def masks_from_reference(
    frames: np.ndarray,
    reference_mask: np.ndarray,
    reference_index: int,
    config: MaskConfig,
    geometry: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    progress: Callable[[str], contextlib.AbstractContextManager] | None = None,
    workers: int = 1,
) -> tuple[np.ndarray, list[str]]:
    """The built-in masks of a clip, as the masks stage makes them: (masks (T,H,W) bool, lines for the log).

    Propagation from ``reference_mask`` of frame ``reference_index``; with ``geometry`` (c2w, K,
    depth: the geometry stage's DUSt3R cameras and per-pixel depth, as :func:`complete_masks`
    takes them), completion, then (``change_gain`` > 0 and some pixel seen elsewhere) a second
    propagation with the change evidence from those masks and its completion. ``progress(description)``,
    if given, is a context manager yielding the ``progress(n)`` callable of one propagation;
    ``workers``: :func:`propagate_masks`' and :func:`complete_masks`'.
    """

    def propagate(description: str, change: np.ndarray | None = None) -> np.ndarray:
        with progress(description) if progress else contextlib.nullcontext() as update:
            return propagate_masks(
                frames, reference_mask, reference_index, config, progress=update, change=change, workers=workers
            )

    masks = propagate("propagating masks")
    if geometry is None:
        return masks, []
    c2w, k, depth = geometry
    masks, line = complete_masks(frames, masks, reference_index, c2w, k, depth, config, workers)
    lines = [line]
    if config.change_gain > 0:
        change, line = change_evidence(frames, masks, c2w, k, depth, config, workers)
        lines.append(line)
        if change.any():
            masks = propagate("propagating masks with the change from the background", change)
            masks, line = complete_masks(frames, masks, reference_index, c2w, k, depth, config, workers)
            lines.append(line)
    return masks, lines
