"""Clean-smoke extraction (paper Sec. 3.1c). Pure numpy, no file I/O.

Light smoke follows the haze model ``I = I_clean (1 - S) + A S`` (with a grey smoke whose
shade may stray from ``A``'s). Dense smoke hides the background, so the paper takes the masked
frame as the smoke; but its thin edges let the background through, where the mask alone says
opacity 1 and the masked frame counts the background as smoke. Its opacity and radiance come
from the same haze model against the background that the camera's motion reveals.
"""

import dataclasses
from collections.abc import Callable

import cv2
import numpy as np

from wildsmoke.clean.reveal import REVEAL_METHODS, DepthCameras, fill_unrevealed, reveal_hidden
from wildsmoke.core.imaging import SMOKE_MASK_LEVEL, to_gray
from wildsmoke.settings import check_settings, setting

# Ridge added to the per-pixel 2x2 normal equations of (S, m). Where the background matches
# the smoke's grey (I_clean = a) the data cannot tell S from m; the ridge then pulls both
# towards 0 (at a typical contrast of 0.1 the bias is about 1e-3 / 0.1 = 1%) and keeps the
# determinant at least NORMAL_RIDGE^2 (the normal matrix is positive semi-definite before it).
NORMAL_RIDGE = 1e-3
# Determinant of the colour-free normal equations (9x the variance of the background's values
# over the three channels and the window) at which a pixel counts half towards the smoke's
# grey: a background of one grey cannot separate S from m, a varied one can. At 0.1 (a spread
# of about 0.1) the ridge, which moves the determinant by about 4e-3, biases the fit by 4%.
GREY_FIT_CONDITION = 0.1
# Least total weight (opacity x conditioning, in pixels) for a fitted grey to be trusted.
GREY_FIT_MIN_WEIGHT = 1.0


def _check_window(window_sigma_px: float) -> None:
    if not window_sigma_px >= 0.0:
        raise ValueError(f"light_smoke: window_sigma_px must be >= 0, got {window_sigma_px}")


def _haze_terms(frame: np.ndarray, clean: np.ndarray, window_sigma_px: float):
    """Data terms of the normal equations of ``I - I_clean = -S I_clean + m`` over a Gaussian window.

    frame, clean: (H,W,3). Returns ``(a11, a12, b1, b2)``, each (H,W): the system is
    ``[[a11, a12], [a12, 3]] (S, m) = (b1, b2)`` before any prior.
    """

    def window(x: np.ndarray) -> np.ndarray:
        return cv2.GaussianBlur(x, (0, 0), window_sigma_px) if window_sigma_px > 0 else x

    clean = clean.astype(np.float32)
    difference = frame.astype(np.float32) - clean
    return (
        window((clean**2).sum(axis=-1)),
        -window(clean.sum(axis=-1)),
        -window((difference * clean).sum(axis=-1)),
        window(difference.sum(axis=-1)),
    )


def _solve(a11, a12, a22, b1, b2):
    """The 2x2 symmetric systems ``[[a11, a12], [a12, a22]] (S, m) = (b1, b2)``, ridged: (S, m, determinant)."""
    a11, a22 = a11 + NORMAL_RIDGE, a22 + NORMAL_RIDGE
    determinant = np.maximum(a11 * a22 - a12**2, NORMAL_RIDGE**2)
    return (a22 * b1 - a12 * b2) / determinant, (a11 * b2 - a12 * b1) / determinant, determinant


def fit_smoke_grey(frames: np.ndarray, background: np.ndarray, soft_masks: np.ndarray, window_sigma_px: float) -> float | None:
    """The smoke's grey (radiance per unit opacity, in [0, 1]) as the video shows it.

    Shapes as in ``light_smoke``. Inside the masks, ``(S, m)`` is fitted with no colour prior;
    where the background's colours spread, that fit separates the smoke's opacity from its
    radiance. The grey is ``sum w m / sum w S`` with ``w = S det / (det + GREY_FIT_CONDITION)``.
    The dark channel's A is the brightest smoke by construction; self-shadowed smoke is darker.
    Returns None when fewer than GREY_FIT_MIN_WEIGHT such pixels exist (a grey background).
    """
    _check_window(window_sigma_px)
    radiance_sum = opacity_sum = 0.0
    for t in range(len(frames)):
        a11, a12, b1, b2 = _haze_terms(frames[t], background[t], window_sigma_px)
        s, m, determinant = _solve(a11, a12, 3.0, b1, b2)
        weight = np.clip(s, 0.0, 1.0) * (soft_masks[t] > SMOKE_MASK_LEVEL) * determinant / (determinant + GREY_FIT_CONDITION)
        radiance_sum += float((weight * m).sum())
        opacity_sum += float((weight * s).sum())
    if opacity_sum < GREY_FIT_MIN_WEIGHT:
        return None
    return float(np.clip(radiance_sum / opacity_sum, 0.0, 1.0))


def light_smoke(
    frames: np.ndarray,
    background: np.ndarray,
    # dense smoke has no atmospheric light: its opacity is fitted only with `fit`, else it is the mask
    smoke_grey: float,
    soft_masks: np.ndarray,
    colour_prior: float,
    window_sigma_px: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Invert the haze model for light smoke, per pixel.

    frames, background: (T,H,W,3) RGB in [0,1]; smoke_grey ``a`` in [0, 1] (the grey of the
    atmospheric light A, or ``fit_smoke_grey``); soft_masks: (T,H,W) f_g(M) in [0,1]. The model
    is ``I = I_clean (1 - S) + m`` with ``m`` the smoke's premultiplied grey radiance: the paper's
    ``S = 1 - (I - A)/(I_clean - A)``, radiance ``A S``, with the smoke's shade free to stray
    from ``a`` at a cost ``colour_prior * (m - a S)^2`` (self-shadowed smoke is darker than its lit
    top). Per pixel, ``(S, m)`` is the least-squares solution over the three channels of the
    pixels around it (Gaussian weights of sigma ``window_sigma_px``; 0 = the pixel alone: the
    video's noise over the contrast ``I_clean - a`` then reaches S unfiltered) plus that prior;
    ``colour_prior -> inf`` is the paper's model with a grey ``A``. Returns (radiance ``m``
    (T,H,W) in [0, S], opacity ``S`` (T,H,W) in [0, 1]), zero outside the masks.
    """
    if not colour_prior >= 0.0:
        raise ValueError(f"light_smoke: colour_prior must be >= 0, got {colour_prior}")
    _check_window(window_sigma_px)
    grey = float(smoke_grey)
    radiance = np.zeros(frames.shape[:3], np.float32)
    opacity = np.zeros(frames.shape[:3], np.float32)
    for t in range(len(frames)):
        a11, a12, b1, b2 = _haze_terms(frames[t], background[t], window_sigma_px)
        s, m, _ = _solve(a11 + colour_prior * grey**2, a12 - colour_prior * grey, 3.0 + colour_prior, b1, b2)
        s = np.clip(s, 0.0, 1.0)
        opacity[t] = s * soft_masks[t]
        radiance[t] = np.clip(m, 0.0, s) * soft_masks[t]
    return radiance, opacity


def masked_smoke(frames: np.ndarray, soft_masks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The paper's dense smoke: radiance ``f_g(M) * grey(I)`` and opacity ``f_g(M)``, each (T,H,W) in [0,1].

    What dense smoke falls back to where the background behind it cannot be fitted: a background
    of one colour (black, as in studio footage) cannot separate opacity from radiance, and a grey
    guessed from the smoke itself scored worse on ScalarFlow's novel view.
    """
    radiance = np.clip(soft_masks * to_gray(frames), 0.0, 1.0).astype(np.float32)
    return radiance, np.clip(soft_masks, 0.0, 1.0).astype(np.float32)


@dataclasses.dataclass(frozen=True)
class ExtractConfig:
    """The extract stage's settings (``extract:`` in the config)."""

    colour_prior: float = setting(
        1.0,
        "weight of (m - a S)^2: how far the smoke's grey may stray from a (large: the paper's inversion)",
        minimum=0,
        maximum=1000,
    )
    smoke_grey: str = setting(
        "fit",
        "the grey a the prior pulls to: fitted to the video where it can be, or the atmospheric light's",
        choices=("fit", "atmospheric"),
    )
    window_sigma_px: float = setting(
        1.0,
        "Gaussian sigma of the neighbourhood S and m are fitted over (0: the pixel alone)",
        unit="px",
        minimum=0,
        maximum=16,
    )
    dense_reveal_window: int = setting(
        32,
        "dense smoke: frames each way searched for the background behind it (0: fill from around)",
        minimum=0,
        maximum=10000,
    )
    dense_reveal_method: str = setting(
        "depth",
        "dense smoke: background behind it by the cameras' depth where they carry one, the rest by flow",
        choices=REVEAL_METHODS,
    )
    dense_clean_margin_px: int = setting(
        3,
        "dense smoke: px the masks grow by before their complement counts as smoke-free background",
        unit="px",
        minimum=0,
        maximum=32,
    )

    def __post_init__(self):
        check_settings(self)


@dataclasses.dataclass
class Extraction:
    """Clean smoke: ``smoke`` (premultiplied radiance) and ``alpha`` (opacity), (T,H,W) in [0, 1].

    ``background`` (T,H,W,3) the background it was fitted against (None: the masked frame);
    ``smoke_grey`` the grey used (None: none fitted); ``notes`` what was decided, in words.
    """

    smoke: np.ndarray
    alpha: np.ndarray
    background: np.ndarray | None
    smoke_grey: float | None
    notes: list[str]


def extract_light(
    frames: np.ndarray, soft_masks: np.ndarray, background: np.ndarray, atmospheric_light: np.ndarray, config: ExtractConfig
) -> Extraction:
    """Light smoke against the dehazed ``background`` (T,H,W,3); ``atmospheric_light`` (3,) RGB.

    The grey is fitted to the video (``smoke_grey: fit``) or, where the background is too uniform
    in colour for that, or with ``atmospheric``, the atmospheric light's mean.
    """
    atmospheric_grey = float(np.mean(atmospheric_light))
    grey, notes = atmospheric_grey, []
    if config.smoke_grey == "fit":
        fitted = fit_smoke_grey(frames, background, soft_masks, config.window_sigma_px)
        if fitted is None:
            notes.append("the background is too uniform in colour to fit the smoke's grey: using the atmospheric light's")
        else:
            grey = fitted
    notes.append(f"smoke grey {grey:.3f} (the atmospheric light's {atmospheric_grey:.3f})")
    smoke, alpha = light_smoke(frames, background, grey, soft_masks, config.colour_prior, config.window_sigma_px)
    return Extraction(smoke, alpha, background, grey, notes)


def extract_dense(
    frames: np.ndarray,
    soft_masks: np.ndarray,
    config: ExtractConfig,
    geometry: DepthCameras | None,
    progress: Callable[[int], object] | None = None,
    workers: int = 1,
) -> Extraction:
    """Dense smoke: fitted against the background other frames reveal behind it, else the masked frame.

    ``geometry``: the cameras' per-pixel depth (None: the background is found by optical flow).
    With ``smoke_grey: fit`` the hidden background is revealed (``reveal_hidden``), push-pull
    fills the rest, and the grey is fitted against it; then opacity and radiance are the haze fit
    of ``light_smoke``: the opacity is not 1 across the smoke's thin edges, as the mask says, and
    the background those edges let through is not counted as smoke, as the paper's masked frame
    ``f_g(M) * grey(I)`` counts it (the two agree where the smoke is opaque). Where the grey cannot
    be fitted (a background of one colour), or with ``atmospheric``, it is the masked frame
    (``masked_smoke``). ``workers``: :func:`~wildsmoke.clean.reveal.reveal_by_depth`'s (the same result on any number).
    """
    grey = background = None
    notes = []
    if config.smoke_grey == "fit":
        hidden = reveal_hidden(
            frames,
            soft_masks,
            config.dense_clean_margin_px,
            config.dense_reveal_window,
            geometry,
            progress=progress,
            workers=workers,
        )
        notes.append(f"{hidden.summary()}; push-pull fills the rest")
        background = fill_unrevealed(hidden.revealed, hidden.clean | hidden.found)
        grey = fit_smoke_grey(frames, background, soft_masks, config.window_sigma_px)
    if grey is None:
        notes.append(
            "the background behind the smoke cannot separate its opacity from its radiance "
            "(uniform in colour, or smoke_grey is not 'fit'): the opacity is the mask"
        )
        smoke, alpha = masked_smoke(frames, soft_masks)
        return Extraction(smoke, alpha, None, None, notes)
    notes.append(f"smoke grey {grey:.3f} fitted")
    smoke, alpha = light_smoke(frames, background, grey, soft_masks, config.colour_prior, config.window_sigma_px)
    return Extraction(smoke, alpha, background, grey, notes)
