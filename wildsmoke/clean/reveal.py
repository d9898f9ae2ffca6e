"""The background behind the smoke, taken from the frames where the motion reveals it. No file I/O.

The camera and the smoke move against each other, so a background point hidden at frame
``t`` is usually seen, smoke-free, a few frames earlier or later. Per frame pair ``(a, a±1)``
the background's optical flow is measured on the smoke-free pixels and filled into the smoke
by push-pull interpolation (the background's motion is smooth; the smoke's is not). Chaining
these one-frame flows outwards from ``t`` maps each hidden pixel to frames ``t±1, t±2, ...``;
the nearest frame in which it lands on a smoke-free pixel gives its value (the median of
several such frames, or the mean of the nearest on each side, measured no better).
:func:`align_to_frames` then corrects what the chained, filled-in flow gets slightly wrong (most
where the background's motion jumps, as at a horizon, which the filling smooths over): light
smoke lets the background's texture show through, so the revealed background is re-registered
to each frame by optical flow between the two, both normalised to local zero mean and unit
contrast (the smoke's haze changes an image's local mean and contrast, not its texture).

Where the cameras carry a per-pixel depth (DUSt3R's pointmaps), :func:`reveal_by_depth` needs no
flow: the background is static, so the smoke-free pixels of nearby frames, lifted to 3D by their
depth and z-buffered into frame ``t`` (the median over the frames), give the depth behind its
smoke; each hidden pixel is then lifted to that depth and looked up, nearest frame first, where
another camera sees it smoke-free and unoccluded. Nothing drifts with the distance to the source
frame, as the chained flow does. What the depth does not find (it may be measured on part of the
background only, as the built-in plane sweep's) the flow reveals, as without depth.

Images are float32 RGB in [0, 1], ``(T, H, W, 3)``; ``clean (T, H, W)`` bool marks pixels with
no smoke at all (the soft masks' support grown by a margin).
"""

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import NamedTuple

import cv2
import numpy as np

from wildsmoke.core.geometry import MIN_DEPTH, lift_gl, pixel_bins, project_gl
from wildsmoke.core.imaging import DisFlow, disk

# A soft mask above this is part of the smoke's support (its Gaussian tail included): such
# pixels may hold faint smoke and never count as clean.
MASK_SUPPORT_LEVEL = 0.01
# Floor of the weight sum of a push-pull cell: a cell with no known pixel takes the coarser
# level's value instead of 0/0.
PUSH_PULL_WEIGHT_FLOOR = 1e-8
# Flow measured closer than this to the smoke is not trusted (px): DIS matches 8 px patches
# (its medium preset) and smooths the field variationally, so the smoke's own motion (or an
# occluder's standstill) bleeds into the background flow next to it.
FLOW_MARGIN_PX = 8
# A warped pixel counts as smoke-free when the bilinear blend of its source's clean indicator
# is above this, i.e. all four source pixels are clean (up to round-off).
SOURCE_CLEAN_LEVEL = 0.99
# How the background behind the smoke is revealed (DehazeConfig.reveal_method, the schema's
# extract.dense_reveal_method): by the cameras' depth where they carry one and by flow for the
# rest, or by flow alone.
REVEAL_METHODS = ("depth", "flow")
# reveal_by_depth: a hidden pixel lifted to 3D counts as seen by a source frame only when its
# depth there is within this fraction of the source's own depth at the pixel it lands on;
# otherwise something else (the smoke, a nearer object) is in front of it, or a depth is wrong.
DEPTH_TOLERANCE = 0.05
# Points per row of the maps that ``sample_at`` hands cv2.remap (which refuses SHRT_MAX rows or more).
SAMPLE_COLUMNS = 1024
# Floor of an inverse depth (1 / world units) before inverting it back: the z-buffer's holes are
# filled by push-pull of 1 / depth, which is 0 only where no depth at all is known.
INVERSE_DEPTH_FLOOR = 1e-6
# Local contrast normalisation before aligning a revealed background to its frame: Gaussian
# window (px), floor added to the local standard deviation (grey in [0, 1]; about 2.5 grey levels,
# below a compressed video's noise: flat, black or saturated areas map to 0, never divide by 0)
# and the grey levels per standard deviation when the result is stored as 8 bits for DIS.
ALIGN_WINDOW_PX = 3.0
ALIGN_CONTRAST_FLOOR = 1e-2
ALIGN_GREY_LEVELS_PER_STD = 40.0
# Gaussian sigma (px) smoothing the alignment flow: the correction is a slowly varying
# registration error, not per-pixel motion.
ALIGN_FLOW_SIGMA_PX = 2.0
# Shorter alignment shifts than this (px) are not rescaled to the cap (the cap divides by the length).
ALIGN_SHIFT_FLOOR = 1e-6


def smoke_free(masks: np.ndarray, margin_px: int) -> np.ndarray:
    """Pixels that are truly smoke-free, ``(T, H, W)`` bool: outside the soft masks' support grown by ``margin_px``."""
    support = (masks > MASK_SUPPORT_LEVEL).astype(np.uint8)
    if margin_px > 0:
        kernel = disk(margin_px)
        support = np.stack([cv2.dilate(m, kernel) for m in support])
    return support == 0


def push_pull(values: np.ndarray, known: np.ndarray) -> np.ndarray:
    """Fill the unknown pixels of ``values (H,W,C)`` smoothly from the ``known (H,W)`` ones.

    Known pixels keep their value. Unknown ones take the weighted average of a 2x coarser
    level (recursively, down to one pixel), upsampled bilinearly. With no known pixel at all
    the result is 0.
    """
    weight = known.astype(np.float32)
    height, width = weight.shape
    if height == 1 and width == 1:
        return values * weight[..., None]
    half_h, half_w = (height + 1) // 2, (width + 1) // 2
    pad = [(0, 2 * half_h - height), (0, 2 * half_w - width)]
    weighted = np.pad(values * weight[..., None], pad + [(0, 0)])
    weight_padded = np.pad(weight, pad)
    cell_weight = weight_padded.reshape(half_h, 2, half_w, 2).sum(axis=(1, 3))
    cell_values = weighted.reshape(half_h, 2, half_w, 2, -1).sum(axis=(1, 3))
    cell_values /= np.maximum(cell_weight, PUSH_PULL_WEIGHT_FLOOR)[..., None]
    coarse = push_pull(cell_values, np.minimum(cell_weight, 1.0))
    upsampled = cv2.resize(coarse, (width, height), interpolation=cv2.INTER_LINEAR).reshape(values.shape)
    return weight[..., None] * values + (1.0 - weight[..., None]) * upsampled


def fill_unrevealed(revealed: np.ndarray, known: np.ndarray) -> np.ndarray:
    """``revealed (T,H,W,3)`` with every pixel not ``known (T,H,W)`` filled by :func:`push_pull`, float32.

    Known: clean or revealed. A background no frame shows (a static camera behind dense smoke)
    is then interpolated from the nearest ones that are seen.
    """
    filled = [frame if frame_known.all() else push_pull(frame, frame_known) for frame, frame_known in zip(revealed, known)]
    return np.stack(filled).astype(np.float32)


def _trusted(clean: np.ndarray) -> np.ndarray:
    """``clean (H,W)`` bool shrunk by FLOW_MARGIN_PX: where a frame's flow measures the background."""
    return cv2.erode(clean.astype(np.uint8), disk(FLOW_MARGIN_PX), borderType=cv2.BORDER_CONSTANT, borderValue=1).astype(bool)


class _BackgroundFlows:
    """The background's one-frame flows ``(H,W,2)``: measured away from the smoke, filled in between.

    Each is computed once and kept while the frames being revealed can still use it.
    """

    def __init__(self, frames: np.ndarray, clean: np.ndarray):
        self._flow = DisFlow(frames, cache_pairs=1)
        self._clean = clean
        self._filled: dict[tuple[int, int], np.ndarray] = {}

    def __call__(self, a: int, b: int) -> np.ndarray:
        if (a, b) not in self._filled:
            self._filled[(a, b)] = push_pull(self._flow(a, b), _trusted(self._clean[a]))
        return self._filled[(a, b)]

    def forget_before(self, frame: int) -> None:
        """Drop the flows between frames earlier than ``frame``."""
        for key in [key for key in self._filled if max(key) < frame]:
            del self._filled[key]


def reveal_background(
    frames: np.ndarray,
    clean: np.ndarray,
    window: int,
    progress: Callable[[int], object] | None = None,
    targets: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The background of each frame where another frame shows it smoke-free.

    ``frames (T,H,W,3)``, ``clean (T,H,W)`` bool. Looks up to ``window`` frames each way,
    nearest first (later before earlier at equal distance). Returns ``revealed (T,H,W,3)``
    (the frame itself where nothing was revealed or the pixel is clean) and ``found (T,H,W)``
    bool (hidden pixels given a revealed value), for the hidden pixels among ``targets (T,H,W)``
    bool (default: all of them). A pixel's value does not depend on which others are targets;
    a frame's search stops once its targets are found, so fewer targets need fewer flows.
    ``progress(1)`` is called per frame.
    """
    n_frames, height, width, _ = frames.shape
    for name, array in (("clean", clean), ("targets", clean if targets is None else targets)):
        if array.shape != frames.shape[:3]:
            raise ValueError(f"reveal_background: {name} {array.shape} does not match frames {frames.shape[:3]}")
    targets = ~clean if targets is None else targets & ~clean
    flows = _BackgroundFlows(frames, clean)
    clean_f = clean.astype(np.float32)
    revealed = frames.copy()
    found = np.zeros(clean.shape, bool)
    for t in range(n_frames):
        rows, cols = np.nonzero(targets[t])
        todo = np.arange(len(rows))  # the targets not found yet; chains[sign]: where each is followed to, (x, y) px
        chains = {sign: (cols.astype(np.float32), rows.astype(np.float32)) for sign in (+1, -1)}
        for distance in range(1, window + 1):
            if not len(todo):
                break
            for sign in (+1, -1):
                source = t + sign * distance
                if not 0 <= source < n_frames or not len(todo):
                    continue
                x, y = chains[sign]
                shift = sample_at(flows(source - sign, source), x, y, cv2.INTER_LINEAR, cv2.BORDER_REPLICATE)
                x, y = x + shift[:, 0], y + shift[:, 1]
                chains[sign] = (x, y)
                hit = (x >= 0) & (x <= width - 1) & (y >= 0) & (y <= height - 1)
                hit &= sample_at(clean_f[source], x, y, cv2.INTER_LINEAR) > SOURCE_CLEAN_LEVEL
                if hit.any():
                    shown = todo[hit]
                    colour = sample_at(frames[source], x[hit], y[hit], cv2.INTER_LINEAR, cv2.BORDER_REPLICATE)
                    revealed[t][rows[shown], cols[shown]] = colour
                    found[t][rows[shown], cols[shown]] = True
                    todo = todo[~hit]
                    chains = {k: (cx[~hit], cy[~hit]) for k, (cx, cy) in chains.items()}
        flows.forget_before(t + 1 - window)
        if progress is not None:
            progress(1)
    return revealed, found


def _lift(depth: np.ndarray, c2w: np.ndarray, k: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """World points (N,3) of the centres of pixels (rows, cols) at ``depth (N,)`` along the camera's view axis."""
    centres = np.stack([cols + 0.5, rows + 0.5], axis=1)  # pixel j covers [j, j+1)
    return lift_gl(centres, depth, c2w, k)


def _background_depth(points: list[np.ndarray], c2w: np.ndarray, k: np.ndarray, height: int, width: int) -> np.ndarray:
    """(H,W) depth of the background in each pixel of one camera, from ``points`` (world, (N_s,3) per frame).

    Each frame's points are z-buffered on their own (nearest in each pixel); a pixel's depth is
    the median over the frames that reach it, so an object that passes through a few frames
    (a walker, a car) does not hide the static background behind it. Push-pull fills the pixels
    no frame reaches.
    """
    nearest = np.full((len(points), height * width), np.inf)
    for layer, cloud in zip(nearest, points):
        index, depth = pixel_bins(cloud, c2w, k, height, width)
        np.minimum.at(layer, index, depth)
    reached = np.isfinite(nearest)
    known = reached.any(axis=0)
    # the median over the frames that reach a pixel: sorted, the unreached (inf) last, the middle one
    # of the `count` reached (the mean of the middle two for an even count, as np.median takes it)
    ordered = np.sort(nearest[:, known], axis=0)
    count = reached[:, known].sum(axis=0)  # >= 1: known
    low = np.take_along_axis(ordered, ((count - 1) // 2)[None], axis=0)[0]
    high = np.take_along_axis(ordered, (count // 2)[None], axis=0)[0]
    median = (low + high) / 2.0
    inverse = np.zeros(height * width, np.float32)
    inverse[known] = 1.0 / median  # finite and > MIN_DEPTH by the z-buffer's test
    inverse = push_pull(inverse.reshape(height, width, 1), known.reshape(height, width))[..., 0]
    return 1.0 / np.maximum(inverse, INVERSE_DEPTH_FLOOR)


def sample_at(
    image: np.ndarray, x: np.ndarray, y: np.ndarray, interpolation: int, border: int = cv2.BORDER_CONSTANT
) -> np.ndarray:
    """``image (H,W[,C])`` sampled at the points ``(x, y)`` (N,) float32 pixel coordinates: (N[,C]), as
    ``cv2.remap`` samples each point whatever the map's layout (outside: 0, or ``border``'s rule).

    cv2.remap takes maps of fewer than SHRT_MAX rows and columns, so the N points are laid out
    as rows of SAMPLE_COLUMNS (the last one padded) rather than one column: a 256 px frame has
    65,536 pixels to look up.
    """
    n = len(x)
    rows = max(1, -(-n // SAMPLE_COLUMNS))
    grid_x = np.zeros(rows * SAMPLE_COLUMNS, np.float32)
    grid_y = np.zeros(rows * SAMPLE_COLUMNS, np.float32)
    grid_x[:n], grid_y[:n] = x, y
    sampled = cv2.remap(
        image, grid_x.reshape(rows, SAMPLE_COLUMNS), grid_y.reshape(rows, SAMPLE_COLUMNS), interpolation, borderMode=border
    )
    return sampled.reshape((rows * SAMPLE_COLUMNS,) + image.shape[2:])[:n]


def reveal_by_depth(
    frames: np.ndarray,
    clean: np.ndarray,
    c2w: np.ndarray,
    k: np.ndarray,
    depth: np.ndarray,
    window: int,
    progress: Callable[[int], object] | None = None,
    targets: np.ndarray | None = None,
    workers: int = 1,
) -> tuple[np.ndarray, np.ndarray]:
    """The background of each frame where another frame shows it smoke-free, found by depth (module docs).

    ``frames (T,H,W,3)``, ``clean (T,H,W)`` bool; OpenGL cameras ``c2w (T,4,4)``, ``k (T,3,3)`` px;
    ``depth (T,H,W)`` each pixel's depth along its camera's view axis (world units, NaN where not
    measured). Frames up to ``window`` away are used, nearest first (later before earlier at equal
    distance). Returns ``revealed`` and ``found`` as :func:`reveal_background` does, for the
    pixels ``targets (T,H,W)`` bool (default: the hidden ones, ``~clean``); a clean target is
    looked up in the other frames too, never in its own. ``workers`` frames are revealed side by
    side (numpy and OpenCV release the GIL; each frame writes its own pixels): the same result.
    ``progress(1)`` is called per frame, in frame order, on the calling thread.
    """
    n_frames, height, width, _ = frames.shape
    targets = ~clean if targets is None else targets
    for name, array in (("clean", clean), ("depth", depth), ("targets", targets)):
        if array.shape != frames.shape[:3]:
            raise ValueError(f"reveal_by_depth: {name} {array.shape} does not match frames {frames.shape[:3]}")
    if c2w.shape != (n_frames, 4, 4) or k.shape != (n_frames, 3, 3):
        raise ValueError(f"reveal_by_depth: cameras {c2w.shape}, {k.shape}: expected ({n_frames},4,4), ({n_frames},3,3)")
    measured = clean & np.isfinite(depth)

    def cloud(s: int) -> np.ndarray:
        rows, cols = np.nonzero(measured[s])
        return _lift(depth[s][rows, cols].astype(np.float64), c2w[s], k[s], rows, cols)

    clean_f = clean.astype(np.float32)
    revealed = frames.copy()
    found = np.zeros(clean.shape, bool)

    def reveal_frame(t: int) -> None:
        rows, cols = np.nonzero(targets[t])
        near = [clouds[s] for s in range(max(0, t - window), min(n_frames, t + window + 1)) if len(clouds[s])]
        if not len(rows) or not near:
            return
        behind = _background_depth(near, c2w[t], k[t], height, width)[rows, cols]
        points = _lift(behind, c2w[t], k[t], rows, cols)
        todo = np.arange(len(rows))  # the targets no nearer frame has shown yet
        for distance in range(1, window + 1):
            for source in (t + distance, t - distance):
                if not 0 <= source < n_frames or not len(todo):
                    continue
                uv, seen_depth = project_gl(points[todo], c2w[source], k[source])
                map_x = (uv[:, 0] - 0.5).astype(np.float32)  # remap samples at pixel centres
                map_y = (uv[:, 1] - 0.5).astype(np.float32)
                hit = (seen_depth > MIN_DEPTH) & (map_x >= 0) & (map_x <= width - 1)
                hit &= (map_y >= 0) & (map_y <= height - 1)
                hit &= sample_at(clean_f[source], map_x, map_y, cv2.INTER_LINEAR) > SOURCE_CLEAN_LEVEL
                own = sample_at(depth[source], map_x, map_y, cv2.INTER_NEAREST)
                with np.errstate(invalid="ignore"):  # NaN (unmeasured) compares False: not seen
                    hit &= np.abs(own - seen_depth) < DEPTH_TOLERANCE * seen_depth
                if hit.any():
                    shown = todo[hit]
                    colour = sample_at(frames[source], map_x[hit], map_y[hit], cv2.INTER_LINEAR)
                    revealed[t][rows[shown], cols[shown]] = colour
                    found[t][rows[shown], cols[shown]] = True
                    todo = todo[~hit]

    with ThreadPoolExecutor(max(1, workers)) as pool:
        clouds = list(pool.map(cloud, range(n_frames)))
        for _ in pool.map(reveal_frame, range(n_frames)):
            if progress is not None:
                progress(1)
    return revealed, found


class Hidden(NamedTuple):
    """What :func:`reveal_hidden` finds: ``revealed (T,H,W,3)``, ``clean``, ``found`` and ``by_depth (T,H,W)`` bool.

    ``by_depth``: the found pixels the cameras' depth revealed; the others in ``found`` the flow did.
    """

    revealed: np.ndarray
    clean: np.ndarray
    found: np.ndarray
    by_depth: np.ndarray

    def summary(self) -> str:
        """One line for the log: how many hidden pixels another frame revealed, and how."""
        hidden = int((~self.clean).sum())
        found = int(self.found.sum())
        share = 100.0 * found / max(hidden, 1)  # max: none hidden
        depth = int(self.by_depth.sum())
        return f"revealed {found} of {hidden} hidden pixels ({share:.1f}%): {depth} by depth, {found - depth} by flow"


class DepthCameras(NamedTuple):
    """Cameras with a per-pixel depth, as ``cameras.h5`` holds them: ``c2w (T,4,4)``, ``K (T,3,3)``, ``depth (T,H,W)``."""

    c2w: np.ndarray
    K: np.ndarray
    depth: np.ndarray


def reveal_hidden(
    frames: np.ndarray,
    masks: np.ndarray,
    margin_px: int,
    window: int,
    cameras: DepthCameras | None = None,
    progress: Callable[[int], object] | None = None,
    workers: int = 1,
) -> Hidden:
    """Reveal every pixel the soft ``masks (T,H,W)``, grown by ``margin_px``, may cover.

    By :func:`reveal_by_depth` when ``cameras`` ``(c2w, K, depth)`` are given; the pixels it does
    not find (a depth measured on part of the background only, as the plane sweep's) and every
    pixel without cameras, by :func:`reveal_background`. ``workers``: :func:`reveal_by_depth`'s.
    """
    clean = smoke_free(masks, margin_px)
    by_depth = np.zeros(clean.shape, bool)
    revealed = frames
    if cameras is not None:
        revealed, by_depth = reveal_by_depth(frames, clean, *cameras, window, progress, workers=workers)
        if by_depth.sum() == (~clean).sum():
            return Hidden(revealed, clean, by_depth, by_depth)
    by_flow, rest = reveal_background(frames, clean, window, None if cameras is not None else progress, targets=~by_depth)
    revealed = np.where(rest[..., None], by_flow, revealed).astype(np.float32)
    return Hidden(revealed, clean, by_depth | rest, by_depth)


def _normalised_grey(image: np.ndarray) -> np.ndarray:
    """(H,W,3) RGB in [0,1] -> (H,W) uint8: grey at local zero mean and unit contrast, 128 +- 40 per std."""
    grey = image.mean(axis=2)
    mean = cv2.GaussianBlur(grey, (0, 0), ALIGN_WINDOW_PX)
    variance = cv2.GaussianBlur(grey * grey, (0, 0), ALIGN_WINDOW_PX) - mean * mean
    std = np.sqrt(np.maximum(variance, 0.0))  # round-off can make the variance slightly negative
    z = (grey - mean) / (std + ALIGN_CONTRAST_FLOOR)
    return np.clip(z * ALIGN_GREY_LEVELS_PER_STD + 128.0, 0.0, 255.0).astype(np.uint8)


def align_to_frames(frames: np.ndarray, revealed: np.ndarray, found: np.ndarray, max_shift_px: float) -> np.ndarray:
    """Re-register the revealed background of each frame to the texture the frame itself shows.

    ``frames``, ``revealed (T,H,W,3)`` RGB in [0,1], ``found (T,H,W)`` bool (as
    ``reveal_background`` returns them). Per frame, DIS flow from the contrast-normalised frame
    to the contrast-normalised revealed background, smoothed (``ALIGN_FLOW_SIGMA_PX``) and
    shortened to at most ``max_shift_px`` px, resamples the revealed background; only ``found``
    pixels change. Returns ``(T,H,W,3)`` float32.
    """
    if max_shift_px < 0:
        raise ValueError(f"align_to_frames: max_shift_px = {max_shift_px}: expected >= 0")
    height, width = found.shape[1:]
    grid_y, grid_x = np.mgrid[0:height, 0:width].astype(np.float32)
    dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
    aligned = np.array(revealed, np.float32, copy=True)
    for t in np.flatnonzero(found.reshape(len(found), -1).any(axis=1)):
        flow = dis.calc(_normalised_grey(frames[t]), _normalised_grey(revealed[t]), None)
        flow = np.stack([cv2.GaussianBlur(flow[..., c], (0, 0), ALIGN_FLOW_SIGMA_PX) for c in range(2)], axis=-1)
        length = np.linalg.norm(flow, axis=-1)
        flow *= np.minimum(1.0, max_shift_px / np.maximum(length, ALIGN_SHIFT_FLOOR))[..., None]
        warped = cv2.remap(
            revealed[t], grid_x + flow[..., 0], grid_y + flow[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        )
        aligned[t][found[t]] = warped[found[t]]
    return aligned


def combine_backgrounds(
    frames: np.ndarray,
    masks: np.ndarray,
    network: np.ndarray,
    revealed: np.ndarray,
    found: np.ndarray,
    weight: float | np.ndarray,
) -> np.ndarray:
    """Blend the revealed background into the network's, inside the soft masks.

    All ``(T,H,W[,3])``; ``network = m net + (1 - m) I`` as ``recover_background`` returns it.
    Where ``found``: ``m ((1 - w) net + w revealed) + (1 - m) I``; elsewhere ``network``. The two
    estimates err differently (the network leaves smoke residue, the revealed one misaligns
    texture), so a blend beats either (DehazeConfig.reveal_weight says how it was chosen).
    ``weight``: one share, or one per pixel ``(T,H,W)``. Frame by frame: no temporary holds the clip.
    """
    out = np.empty(network.shape, np.float32)
    for t in range(len(network)):
        m = masks[t][..., None]
        share = weight if np.ndim(weight) == 0 else np.asarray(weight[t])[..., None]
        blended = (1.0 - share) * network[t] + share * (m * revealed[t] + (1.0 - m) * frames[t])
        out[t] = np.where(found[t][..., None], blended, network[t])
    return out
