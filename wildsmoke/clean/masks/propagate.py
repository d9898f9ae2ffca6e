"""One-shot smoke mask propagation, boundary smoothing f_g and the light/dense decision.

Pure numerics (numpy, OpenCV, torch on CPU); no file I/O. Stands in for SegGPT in the paper's
Sec. 3.1(a): from one annotated reference frame, masks for every frame of the clip.

Method (``propagate_masks``):
1. Per-pixel features of each frame: colour (Lab, saturation, darkest channel), local
   contrast at three scales, smoothed context at two scales, gradient energy, and motion
   relative to the background (DIS optical flow to the neighbouring frames minus the flow
   interpolated from outside the previous mask: smoke does not move with the camera).
2. A small MLP learned from the reference (frame, mask) pair gives a per-pixel smoke
   log-likelihood ratio ("evidence"); during the first pass it keeps learning from the
   confident pixels of the frames it has segmented (plus the reference and a memory of
   earlier frames), so that it adapts to background the camera reveals.
3. A per-pixel log-odds filter carries the mask from frame to frame: the state decays
   towards "background" unless evidence refreshes it, weak evidence (inside a dead zone) is
   ignored so ambiguous pixels keep their state, and the boundary moves at most
   ``max_step_px`` per frame. Connected components that do not touch the previous mask are
   dropped and holes are filled.
4. Refinement: a fresh classifier learned from all frames of the first pass (a far more
   varied background sample than any single frame) re-runs the filter.

Completion (``complete_masks``, when the cameras carry DUSt3R's per-pixel depth): the faint
smoke at the masks' edge (opacity 0.03-0.15) looks like the background through it, so the
classifier misses it. Against the background that other frames show at the same 3D point
(``reveal.reveal_by_depth``), its haze-model opacity shows: pixels within ``complete_reach_px``
of a mask whose smoothed opacity exceeds ``complete_opacity`` join it.

Change evidence (``change_evidence``, with the same depth): smoke whose colour is close to the
background's (light smoke over a pale wall or a grey sky) gives the classifier little to see,
and the masks shrink over the clip as the filter's state decays. The same 3D point seen
smoke-free in another frame shows the change the smoke makes; the colour distance to it, over
the background's own level of change away from the masks, is added to the evidence of a second
propagation (``change_gain``; 6 was chosen on the scene suite, bench/sweep_masks_change.py). It
is off by default: a moving object in the background is change too and joins the masks, and the
extraction does not gain from it (bench/results/suite_extraction_change_gain6.md).

Frames later than the reference are processed forwards from it, earlier ones backwards.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from typing import NamedTuple

import cv2
import numpy as np
import torch
from scipy import ndimage

from wildsmoke.core.device import torch_threads
from wildsmoke.core.imaging import DisFlow, disk
from wildsmoke.core.optim import Adam
from wildsmoke.settings import check_settings, setting

# ---- numerical guards -------------------------------------------------------------------
# Floor for a local variance before its square root: flat, black or saturated frames have
# exactly zero variance (and round-off can make it slightly negative).
EPS_VARIANCE = 1e-6

# Offset inside the log of local standard deviation and gradient magnitude, about 2.5 grey
# levels out of 255: below the noise of a compressed video, keeps log finite on flat areas.
LOG_OFFSET = 1e-2

# Floor for the total weight of a normalised convolution: where no background pixel lies
# within reach (full-frame mask) the interpolated background flow is then zero.
EPS_WEIGHT = 1e-6

# Floor for a feature's standard deviation when standardising: constant features (black
# or saturated reference frames) then map to zero instead of dividing by zero.
EPS_FEATURE_STD = 1e-6

# Floor for a class frequency in the class-balancing weights: an empty or full label set
# keeps finite weights.
EPS_CLASS_FREQUENCY = 1e-3

# ---- fixed method constants ---------------------------------------------------------------
# Log-odds given to pixels added by hole filling or removed as detached components: just on
# their new side of the decision, so the next frame's evidence decides them.
RESET_LOGIT = 0.1

# Scales (pixels of the processing grid) of the local-contrast and context features.
CONTRAST_SIGMAS_PX = (1.0, 2.5, 6.0)

CONTEXT_SIGMAS_PX = (3.0, 8.0)

GRADIENT_SIGMA_PX = 1.5

# torch intra-op threads while propagating: the MLP's batches are tiny, and on a shared
# machine more threads cost far more in contention than they gain (measured 3 s vs 4-25 s).
# The rule's second thread computes the next frame's features meanwhile (_Clip.along).
TORCH_THREADS = 1

# Defaults of ``smoke_visibility`` (also the defaults of the matching MaskConfig fields).
VISIBILITY_CORE_FRACTION = 0.5

VISIBILITY_RING_PX = 8

# Largest share a training-set fraction may take: the ratio share / (1 - share) that sizes
# the other part stays finite (at most 19).
MAX_SHARE = 0.95

# Optical-flow fields kept per clip (each frame needs its two neighbours' flows).
FLOW_CACHE_PAIRS = 8


@dataclasses.dataclass(frozen=True)
class MaskConfig:
    """Parameters of mask propagation, f_g and the smoke-type decision.

    Pixel lengths are in pixels of the processing grid: the frames as given, or downscaled
    so that their longer side is ``max_side_px``.
    """

    smoothing_sigma: float = setting(1.5, "f_g Gaussian sigma, pixels of the frames given (0 = off)", minimum=0.0, maximum=50.0)
    max_side_px: int = setting(
        256, "longer side of the processing grid; larger frames are downscaled", unit="px", minimum=64, maximum=4096
    )
    max_step_px: float = setting(4.0, "largest boundary motion per frame", unit="px", minimum=1.0, maximum=32.0)
    label_band_px: float = setting(
        0.0, "pixels this close to a mask boundary are never training labels", unit="px", minimum=0.0, maximum=16.0
    )
    evidence_deadzone: float = setting(1.0, "|log-likelihood ratio| below this is ignored", minimum=0.0, maximum=6.0)
    evidence_clip: float = setting(6.0, "log-likelihood ratios are clipped to +-this", minimum=1.0, maximum=20.0)
    evidence_sigma_px: float = setting(1.0, "Gaussian smoothing of the evidence map", unit="px", minimum=0.0, maximum=8.0)
    state_clip: float = setting(
        1.5, "per-pixel log-odds state is clipped to +-this: the inertia of the mask", minimum=0.5, maximum=20.0
    )
    state_decay: float = setting(
        0.8, "per-frame factor pulling the state towards state_rest (0..1; 1 = no decay)", minimum=0.0, maximum=1.0
    )
    state_rest: float = setting(-1.0, "log-odds the state decays to without evidence", minimum=-10.0, maximum=0.0)
    label_confidence: float = setting(
        0.8, "|state| / state_clip a pixel needs to become a training label", minimum=0.0, maximum=1.0
    )
    anchor_fraction: float = setting(
        0.8, "share of reference-frame samples in each update's training set", minimum=0.0, maximum=0.95
    )
    memory_fraction: float = setting(1.0, "memory samples per update, relative to the newest frame's", minimum=0.0, maximum=4.0)
    samples_per_frame: int = setting(8000, "training pixels drawn per frame", minimum=500, maximum=100000)
    memory_samples_per_frame: int = setting(2000, "of those, kept in the memory of earlier frames", minimum=0, maximum=100000)
    hidden_units: int = setting(32, "width of the two hidden layers of the MLP", minimum=4, maximum=256)
    initial_steps: int = setting(300, "Adam steps on the reference frame", minimum=10, maximum=5000)
    update_steps: int = setting(30, "Adam steps per frame during the first pass", minimum=0, maximum=1000)
    refine_passes: int = setting(1, "refinement passes with a classifier learned from all frames", minimum=0, maximum=5)
    refine_samples_per_frame: int = setting(
        2000, "training pixels per frame for the refinement classifier", minimum=100, maximum=100000
    )
    refine_anchor_fraction: float = setting(
        0.2, "share of reference samples in the refinement training set", minimum=0.0, maximum=0.95
    )
    refine_steps: int = setting(600, "Adam steps of the refinement classifier", minimum=10, maximum=10000)
    batch_size: int = setting(2048, "pixels per Adam step", minimum=64, maximum=65536)
    learning_rate: float = setting(1e-2, "Adam learning rate", minimum=1e-05, maximum=1.0)
    weight_decay: float = setting(1e-4, "Adam L2 weight decay", minimum=0.0, maximum=1.0)
    flow_background_sigma_px: float = setting(
        12.0, "reach of the background-flow interpolation into the mask", unit="px", minimum=1.0, maximum=100.0
    )
    flow_exclusion_px: int = setting(
        5, "dilation of the previous mask excluded from the background flow", unit="px", minimum=0, maximum=50
    )
    seed: int = setting(0, "seed of weight initialisation and sampling", minimum=0, maximum=2147483647)
    visibility_threshold: float = setting(0.4, 'smoke_visibility below this is "dense", else "light"', minimum=0.0, maximum=1.0)
    visibility_core_fraction: float = setting(
        VISIBILITY_CORE_FRACTION, "deepest share of the mask used as the smoke core", minimum=0.0, maximum=0.95
    )
    visibility_ring_px: int = setting(
        VISIBILITY_RING_PX, "width of the background ring around the mask", unit="px", minimum=2, maximum=64
    )
    complete_reach_px: int = setting(
        4,
        "completion: farthest a pixel may lie from a mask to join it, px of the frames (0 = off)",
        unit="px",
        minimum=0,
        maximum=32,
    )
    complete_opacity: float = setting(
        0.08, "completion: least smoothed opacity against the revealed background", minimum=0.0, maximum=1.0
    )
    complete_sigma_px: float = setting(
        1.0, "completion: Gaussian smoothing of that opacity, px", unit="px", minimum=0.0, maximum=8.0
    )
    complete_window: int = setting(32, "completion: frames each way searched for the background", minimum=1, maximum=10000)
    change_gain: float = setting(
        0.0,
        "change evidence: log-odds per unit log of change over the background's own (0 = off)",
        minimum=0.0,
        maximum=20.0,
    )
    change_ratio: float = setting(
        3.0, "change evidence: change over the background's own level that counts as neutral", minimum=1.0, maximum=100.0
    )
    change_sigma_px: float = setting(
        1.0, "change evidence: Gaussian smoothing of the colour difference, px", unit="px", minimum=0.0, maximum=8.0
    )

    def __post_init__(self):
        check_settings(self)


def _signed_distance(mask: np.ndarray) -> np.ndarray:
    """(H,W) bool -> (H,W) float32 signed distance in pixels, positive inside the mask.

    Clipped to the image diagonal, which is what an empty or full mask (no boundary) gets.
    """
    h, w = mask.shape
    far = float(np.hypot(h, w))
    m8 = mask.astype(np.uint8)
    if not m8.any():
        return np.full(mask.shape, -far, np.float32)
    if m8.all():
        return np.full(mask.shape, far, np.float32)
    inside = cv2.distanceTransform(m8, cv2.DIST_L2, 3)
    outside = cv2.distanceTransform(1 - m8, cv2.DIST_L2, 3)
    return np.clip(inside - outside, -far, far).astype(np.float32)


def blur(x: np.ndarray, sigma: float) -> np.ndarray:
    return cv2.GaussianBlur(x, (0, 0), sigma)


def _appearance_features(img: np.ndarray) -> np.ndarray:
    """(H,W,3) float32 RGB in [0,1] -> (H,W,17) float32 colour, contrast and context."""
    lab = cv2.cvtColor(img, cv2.COLOR_RGB2Lab) / np.array([100.0, 128.0, 128.0], np.float32)
    lum = np.ascontiguousarray(lab[..., 0])
    darkest = img.min(axis=2)
    sat = img.max(axis=2) - darkest
    feats = [lab[..., 0], lab[..., 1], lab[..., 2], sat, darkest]
    for s in CONTRAST_SIGMAS_PX:
        mean = blur(lum, s)
        var = blur(lum * lum, s) - mean * mean
        feats.append(np.log(np.sqrt(np.maximum(var, EPS_VARIANCE)) + LOG_OFFSET))
    for s in CONTEXT_SIGMAS_PX:
        feats += [blur(lum, s) - lum, blur(sat, s), blur(darkest, s)]
    gx = cv2.Sobel(lum, cv2.CV_32F, 1, 0)
    gy = cv2.Sobel(lum, cv2.CV_32F, 0, 1)
    feats.append(np.log(blur(np.sqrt(gx * gx + gy * gy), GRADIENT_SIGMA_PX) + LOG_OFFSET))
    return np.stack(feats, axis=-1).astype(np.float32)


def _neighbour_flows(flow: DisFlow, t: int, n_frames: int, size: tuple[int, int]) -> list[np.ndarray]:
    """Frame t's flows (H,W,2) float32 to the next and the previous frame, per frame step (a clip end
    mirrors the other neighbour; a single frame of ``size (H,W)`` has no motion)."""
    flows = []
    for step in (1, -1):
        if 0 <= t + step < n_frames:
            flows.append(flow(t, t + step) * step)
        elif 0 <= t - step < n_frames:
            flows.append(-flow(t, t - step) * step)
        else:
            flows.append(np.zeros(size + (2,), np.float32))
    return flows


def _motion_features(flows: list[np.ndarray], prior: np.ndarray, cfg: MaskConfig) -> np.ndarray:
    """(H,W,6) float32: ``flows`` (:func:`_neighbour_flows`) minus the background flow interpolated
    from outside the dilated ``prior`` mask, and log magnitudes."""
    outside = 1.0 - cv2.dilate(prior.astype(np.uint8), disk(cfg.flow_exclusion_px)).astype(np.float32)
    weight = blur(outside, cfg.flow_background_sigma_px) + EPS_WEIGHT
    feats = []
    for f in flows:
        residual = np.stack([f[..., c] - blur(f[..., c] * outside, cfg.flow_background_sigma_px) / weight for c in range(2)], -1)
        feats += [residual[..., 0], residual[..., 1], np.log1p(np.linalg.norm(residual, axis=2))]
    return np.stack(feats, axis=-1).astype(np.float32)


class _MLP:
    """Two-hidden-layer ReLU MLP on CPU, returning logits; own RNG, no global torch state."""

    def __init__(self, n_in: int, cfg: MaskConfig, seed: int):
        self.gen = torch.Generator().manual_seed(seed)
        sizes = [n_in, cfg.hidden_units, cfg.hidden_units, 1]
        self.params = []
        for a, b in zip(sizes[:-1], sizes[1:]):
            bound = 1.0 / np.sqrt(a)  # PyTorch's default uniform init; the fan-in a is a layer width >= 1
            wgt = (torch.rand(a, b, generator=self.gen) * 2 - 1) * bound
            bias = (torch.rand(b, generator=self.gen) * 2 - 1) * bound
            self.params += [wgt.requires_grad_(), bias.requires_grad_()]
        self.opt = Adam(self.params, lr=cfg.learning_rate, weight_decay=cfg.weight_decay)
        self.batch = cfg.batch_size

    def _forward(self, x: torch.Tensor) -> torch.Tensor:
        w1, b1, w2, b2, w3, b3 = self.params
        h = torch.relu(x @ w1 + b1)
        h = torch.relu(h @ w2 + b2)
        return (h @ w3 + b3)[:, 0]

    def fit(self, x: np.ndarray, y: np.ndarray, steps: int) -> None:
        """x (N,D) float32, y (N,) float32 in {0,1}; class-balanced logistic loss."""
        if steps <= 0 or len(x) == 0:
            return
        xt = torch.from_numpy(np.ascontiguousarray(x, np.float32))
        yt = torch.from_numpy(np.ascontiguousarray(y, np.float32))
        p_fg = float(np.clip(y.mean(), EPS_CLASS_FREQUENCY, 1.0 - EPS_CLASS_FREQUENCY))
        wt = torch.where(yt > 0.5, 0.5 / p_fg, 0.5 / (1.0 - p_fg))
        for _ in range(steps):
            idx = torch.randint(0, len(xt), (self.batch,), generator=self.gen)
            loss = torch.nn.functional.binary_cross_entropy_with_logits(self._forward(xt[idx]), yt[idx], weight=wt[idx])
            self.opt.zero_grad()
            loss.backward()
            self.opt.step()

    def logits(self, x: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return self._forward(torch.from_numpy(np.ascontiguousarray(x, np.float32))).numpy()

    def copy(self) -> "_MLP":
        new = object.__new__(_MLP)
        new.gen = torch.Generator().set_state(self.gen.get_state())
        new.params = [p.detach().clone().requires_grad_() for p in self.params]
        new.opt = self.opt.copy_to(new.params)
        new.batch = self.batch
        return new


class _PriorFree(NamedTuple):
    """What a frame's features need besides the previous mask: ``appearance (H,W,17)`` and
    ``flows`` (:func:`_neighbour_flows`)."""

    appearance: np.ndarray
    flows: list[np.ndarray]


class _Clip:
    """Frames on the processing grid with their standardised per-pixel features.

    A frame's features are its prior-free part (appearance, the flows to its neighbours) and the
    motion relative to the background, which needs the previous mask. Along an order of frames,
    with ``workers`` 2 or more, :meth:`along` computes the next frame's prior-free part in a worker
    thread meanwhile (OpenCV and torch release the GIL): the same features, one core's work
    overlapped with the other's.
    """

    def __init__(self, frames: np.ndarray, ref_index: int, ref_mask: np.ndarray, cfg: MaskConfig, workers: int):
        self.frames = frames
        self.n = len(frames)
        self.cfg = cfg
        self.workers = workers
        self.flow = DisFlow(frames, FLOW_CACHE_PAIRS)
        self.reference_part = self._prior_free(ref_index)
        f0 = self._raw(ref_mask, self.reference_part)
        flat = f0.reshape(-1, f0.shape[-1])
        self.mean = flat.mean(axis=0)
        self.std = np.maximum(flat.std(axis=0), EPS_FEATURE_STD)
        self.dim = f0.shape[-1]

    def _prior_free(self, t: int) -> _PriorFree:
        return _PriorFree(_appearance_features(self.frames[t]), _neighbour_flows(self.flow, t, self.n, self.frames.shape[1:3]))

    def along(self, order: list[int]) -> Iterator[tuple[int, _PriorFree]]:
        """(t, prior-free part) for each frame t of ``order``; with workers, the next one's computed meanwhile.

        DisFlow is not safe for two threads at once: while an iteration lasts, only its worker
        computes flows (one frame at a time), and each iteration is consumed, its worker joined,
        before the next starts.
        """
        if self.workers < 2:
            yield from ((t, self._prior_free(t)) for t in order)
            return
        with ThreadPoolExecutor(1) as worker:
            ahead = worker.submit(self._prior_free, order[0]) if order else None
            for i, t in enumerate(order):
                part = ahead.result()
                if i + 1 < len(order):
                    ahead = worker.submit(self._prior_free, order[i + 1])
                yield t, part

    def _raw(self, prior: np.ndarray, part: _PriorFree) -> np.ndarray:
        return np.concatenate([part.appearance, _motion_features(part.flows, prior, self.cfg)], -1)

    def features(self, prior: np.ndarray, part: _PriorFree) -> np.ndarray:
        """(H*W, D) standardised features of a frame given the previous mask ``prior`` and the
        frame's prior-free ``part`` (:meth:`along`)."""
        return ((self._raw(prior, part) - self.mean) / self.std).reshape(-1, self.dim)


def _label_pixels(mask: np.ndarray, band_px: float, state: np.ndarray | None, confidence: float) -> np.ndarray:
    """Flat indices of pixels usable as training labels: farther than band_px from the mask
    boundary and, given a log-odds state, with |state| >= confidence."""
    d = _signed_distance(mask)
    ok = np.abs(d) > band_px
    if state is not None:
        ok &= np.abs(state) >= confidence
    return np.flatnonzero(ok.ravel())


def _draw(rng: np.random.Generator, feats: np.ndarray, mask: np.ndarray, idx: np.ndarray, n: int):
    pick = rng.choice(idx, size=min(n, len(idx)), replace=False) if len(idx) else idx
    return feats[pick], mask.ravel()[pick].astype(np.float32)


def _filter_step(state: np.ndarray, evidence: np.ndarray, prev: np.ndarray, cfg: MaskConfig) -> tuple[np.ndarray, np.ndarray]:
    """One log-odds update. state (H,W) float32 log-odds, evidence (H,W) raw logits,
    prev (H,W) bool previous mask -> (new state, new mask)."""
    c = cfg.state_clip
    e = np.sign(evidence) * np.maximum(np.abs(evidence) - cfg.evidence_deadzone, 0.0)
    e = np.clip(e, -cfg.evidence_clip, cfg.evidence_clip).astype(np.float32)
    if cfg.evidence_sigma_px > 0:
        e = blur(e, cfg.evidence_sigma_px)
    state = np.clip(cfg.state_decay * state + (1.0 - cfg.state_decay) * cfg.state_rest + e, -c, c).astype(np.float32)
    mask = state > 0
    labels, n = ndimage.label(mask)
    keep = np.zeros(n + 1, bool)
    keep[np.unique(labels[mask & prev])] = True
    keep[0] = False
    attached = keep[labels]
    state[mask & ~attached] = -RESET_LOGIT
    mask = attached
    far = np.abs(_signed_distance(prev)) > cfg.max_step_px
    mask[far] = prev[far]
    state[far] = np.where(prev[far], c, -c)
    filled = ndimage.binary_fill_holes(mask)
    state[filled & ~mask] = RESET_LOGIT
    return state, filled


def _run_filter(
    clip: _Clip,
    ref_mask: np.ndarray,
    order: list[int],
    clf: _MLP,
    anchor,
    cfg: MaskConfig,
    rng: np.random.Generator,
    learn: bool,
    out: np.ndarray,
    progress,
    extra: np.ndarray | None,
) -> None:
    """Propagate from the reference along ``order`` (frame indices moving away from it),
    writing masks into ``out``. With ``learn`` the classifier keeps learning (first pass);
    ``extra (T,h,w)`` log-likelihood ratios, if given, add to the classifier's evidence."""
    h, w = ref_mask.shape
    c = cfg.state_clip
    state = np.where(ref_mask, c, -c).astype(np.float32)
    prev = ref_mask
    x0, y0 = anchor
    mem_x = np.zeros((len(order) * cfg.memory_samples_per_frame, clip.dim), np.float32)
    mem_y = np.zeros(len(mem_x), np.float32)
    n_mem = 0
    recent = None
    for t, part in clip.along(order):
        feats = clip.features(prev, part)
        if learn and recent is not None:
            xs, ys = [recent[0]], [recent[1]]
            n_new = len(recent[0])
            share = min(cfg.anchor_fraction, MAX_SHARE)
            n_anchor = int(round(n_new * share / (1.0 - share)))
            if n_anchor and len(x0):
                ia = rng.integers(0, len(x0), n_anchor)
                xs.append(x0[ia])
                ys.append(y0[ia])
            n_from_mem = min(n_mem, int(round(n_new * cfg.memory_fraction)))
            if n_from_mem:
                im = rng.choice(n_mem, n_from_mem, replace=False)
                xs.append(mem_x[im])
                ys.append(mem_y[im])
            clf.fit(np.concatenate(xs), np.concatenate(ys), cfg.update_steps)
        evidence = clf.logits(feats).reshape(h, w)
        if extra is not None:
            evidence = evidence + extra[t]
        state, mask = _filter_step(state, evidence, prev, cfg)
        out[t] = mask
        prev = mask
        if learn:
            idx = _label_pixels(mask, cfg.label_band_px, state, cfg.label_confidence * cfg.state_clip)
            recent = _draw(rng, feats, mask, idx, cfg.samples_per_frame)
            k = min(cfg.memory_samples_per_frame, len(recent[0]))
            mem_x[n_mem : n_mem + k] = recent[0][:k]
            mem_y[n_mem : n_mem + k] = recent[1][:k]
            n_mem += k
        if progress is not None:
            progress(1)


def _check_inputs(frames: np.ndarray, reference_mask: np.ndarray, reference_index: int, change: np.ndarray | None) -> None:
    if frames.ndim != 4 or frames.shape[-1] != 3 or min(frames.shape[:3]) == 0:
        raise ValueError(f"frames must be (T,H,W,3) with T, H, W >= 1, got {frames.shape}")
    if reference_mask.shape != frames.shape[1:3]:
        raise ValueError(f"reference_mask {reference_mask.shape} does not match frames {frames.shape[1:3]}")
    if not 0 <= reference_index < len(frames):
        raise ValueError(f"reference_index {reference_index} outside 0..{len(frames) - 1}")
    if not reference_mask.any():
        raise ValueError("reference_mask is empty")
    if change is not None and change.shape != frames.shape[:3]:
        raise ValueError(f"change evidence {change.shape} does not match frames {frames.shape[:3]}")
    if change is not None and not np.isfinite(change).all():
        raise ValueError("change evidence is not finite everywhere; expected finite log-likelihood ratios")


def propagate_masks(
    frames: np.ndarray,
    reference_mask: np.ndarray,
    reference_index: int,
    config: MaskConfig,
    progress: Callable[[int], object] | None = None,
    change: np.ndarray | None = None,
    workers: int = 1,
) -> np.ndarray:
    """One-shot propagation of a reference smoke mask to every frame.

    frames (T,H,W,3) float32 RGB in [0,1]; reference_mask (H,W) bool, not empty (the annotation
    of frame ``reference_index``). Returns hard masks (T,H,W) bool; the reference frame's mask
    is ``reference_mask`` unchanged. ``progress(n)`` (e.g. ``tqdm.update``) is called as frames
    of the final pass are done; the calls add up to T. torch runs on ``TORCH_THREADS``
    intra-op threads meanwhile. ``change (T,H,W)``, if given, is evidence of smoke from the
    background seen in other frames (``change_evidence``), added to the classifier's. With
    ``workers`` 2 or more a worker thread computes the next frame's features meanwhile: the same masks.
    """
    change = None if change is None else np.asarray(change, np.float32)
    with torch_threads(TORCH_THREADS):
        return _propagate(
            np.asarray(frames, np.float32), np.asarray(reference_mask, bool), reference_index, config, progress, change, workers
        )


def _propagate(
    frames: np.ndarray,
    reference_mask: np.ndarray,
    reference_index: int,
    cfg: MaskConfig,
    progress: Callable[[int], object] | None,
    change: np.ndarray | None,
    workers: int,
) -> np.ndarray:
    """propagate_masks without the thread setting; frames float32, reference_mask bool."""
    _check_inputs(frames, reference_mask, reference_index, change)
    n, h, w = frames.shape[:3]
    out_full = np.zeros((n, h, w), bool)
    out_full[reference_index] = reference_mask
    if progress is not None:
        progress(1)
    if n == 1:
        return out_full
    scale = min(1.0, cfg.max_side_px / max(h, w))
    if scale < 1.0:
        size = (max(int(round(w * scale)), 1), max(int(round(h * scale)), 1))
        work = np.stack([cv2.resize(f, size, interpolation=cv2.INTER_AREA) for f in frames])
        if change is not None:
            change = np.stack([cv2.resize(c, size, interpolation=cv2.INTER_AREA) for c in change])
        ref = cv2.resize(reference_mask.astype(np.float32), size, interpolation=cv2.INTER_AREA) > 0.5
        if not ref.any():  # a tiny annotation: keep its brightest downscaled pixel
            small = cv2.resize(reference_mask.astype(np.float32), size, interpolation=cv2.INTER_AREA)
            ref = small >= small.max()
    else:
        work, ref = frames, reference_mask
    work = np.clip(work, 0.0, 1.0)
    rng = np.random.default_rng(cfg.seed)
    clip = _Clip(work, reference_index, ref, cfg, workers)
    forward = list(range(reference_index + 1, n))
    backward = list(range(reference_index - 1, -1, -1))

    f_ref = clip.features(ref, clip.reference_part)
    anchor = _draw(rng, f_ref, ref, _label_pixels(ref, cfg.label_band_px, None, 0.0), cfg.samples_per_frame)
    base = _MLP(clip.dim, cfg, cfg.seed)
    base.fit(*anchor, cfg.initial_steps)

    masks = np.zeros((n,) + ref.shape, bool)
    masks[reference_index] = ref
    last = cfg.refine_passes == 0
    for order in (forward, backward):
        if order:
            _run_filter(clip, ref, order, base.copy(), anchor, cfg, rng, True, masks, progress if last else None, change)
    for p in range(cfg.refine_passes):
        last = p == cfg.refine_passes - 1
        xs, ys = [], []
        for t, part in clip.along(list(range(n))):
            prior = masks[t - 1] if t > reference_index else masks[min(t + 1, n - 1)] if t < reference_index else ref
            feats = clip.features(prior, part)
            x, y = _draw(
                rng, feats, masks[t], _label_pixels(masks[t], cfg.label_band_px, None, 0.0), cfg.refine_samples_per_frame
            )
            xs.append(x)
            ys.append(y)
        share = min(cfg.refine_anchor_fraction, MAX_SHARE)
        n_anchor = int(round(sum(len(x) for x in xs) * share / (1.0 - share)))
        if n_anchor:
            ia = rng.integers(0, len(anchor[0]), n_anchor)
            xs.append(anchor[0][ia])
            ys.append(anchor[1][ia])
        clf = _MLP(clip.dim, cfg, cfg.seed + 1 + p)
        clf.fit(np.concatenate(xs), np.concatenate(ys), cfg.refine_steps)
        refined = np.zeros_like(masks)
        refined[reference_index] = ref
        for order in (forward, backward):
            if order:
                _run_filter(clip, ref, order, clf, anchor, cfg, rng, False, refined, progress if last else None, change)
        masks = refined

    if scale < 1.0:
        for t in range(n):
            if t != reference_index:
                out_full[t] = cv2.resize(masks[t].astype(np.float32), (w, h), interpolation=cv2.INTER_LINEAR) > 0.5
    else:
        out_full[:] = masks
        out_full[reference_index] = reference_mask
    return out_full


def smooth_boundary(masks: np.ndarray, sigma_px: float) -> np.ndarray:
    """f_g: (T,H,W) bool -> (T,H,W) float32 in [0,1], each frame Gaussian-smoothed with
    sigma ``sigma_px`` pixels (edges replicated); sigma 0 returns the masks as float."""
    m = np.asarray(masks, bool).astype(np.float32)
    if sigma_px < 0:
        raise ValueError(f"sigma_px must be >= 0, got {sigma_px}")
    if sigma_px == 0 or m.size == 0:
        return m
    out = np.stack([cv2.GaussianBlur(f, (0, 0), sigma_px, borderType=cv2.BORDER_REPLICATE) for f in m])
    return np.clip(out, 0.0, 1.0).astype(np.float32)
