"""Multi-view supervision from a single video (paper Sec. 3.3, App. A.4-A.5). Pure numerics, no I/O.

The paper asks SV4D 2.0 for novel views of every clip at azimuth offsets [-10, 10, 20, 30] deg
relative to each frame's camera, about the centre of the initial point cloud. Here:

- :func:`orbit_pose` turns a camera about a pivot (App. A.4); :func:`clips` splits a video into
  clips that share one frame; :func:`frame_weights` down-weights late generated frames (App. A.5).
- :func:`builtin` makes the novel views without downloaded weights: each image row's smoke run
  is a radially symmetric cross-section whose centre sits at a depth proxy (the points' depths
  over a vertical plane through their centre); each offset camera sees it with its centre
  moved, composited as an emission-absorption medium and averaged over a range of centre depths.
- :func:`import_sv4d` converts real SV4D 2.0 outputs (white background, 576x576) to smoke on black.
- :func:`render_density` ray-marches a density volume (the ground truth of the synthetic scenes)
  so that views can be scored; :func:`view_scores` (SSIM from ``metrics``) and :func:`contact_sheet` score
  and show them.

Conventions: cameras are OpenGL camera-to-world 4x4 (x right, y up, looking along -z), ``K`` 3x3
in pixels, pixel (col j, row i) covers [j, j+1) x [i, i+1); a world point ``X`` projects with
``x_c = R^T (X - C)``, ``u = fx x_c / (-z_c) + cx``, ``v = cy - fy y_c / (-z_c)``. Smoke images are
premultiplied grey radiance on black ``smoke (H,W)`` with opacity ``alpha (H,W)``, both in [0, 1].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wildsmoke.settings import check_settings, setting

GENERATORS = ("auto", "prior", "builtin", "sv4d")


@dataclass(frozen=True)
class ViewsConfig:
    """Settings of the views stage (units and ranges in the comments)."""

    # auto: sv4d where the scene has SV4D clips (its `views` folder), else builtin; prior: the learned view
    # prior's correction of the built-in views (wildsmoke/views/prior_model.py); builtin: the 2.5-D lift alone
    generator: str = setting(
        "auto", "where the views come from (auto: sv4d if the scene has clips, else builtin)", choices=GENERATORS
    )
    prior_weights: str | None = setting(
        None, "the view prior's weights (rule prior_model's view_prior.pt); null: the shipped ones"
    )
    # three each side of the input path, so that a novel camera on either side is near some. The paper
    # asks SV4D 2.0 for -10, 10, 20, 30: set those (or whatever was generated) when importing SV4D videos.
    # Six views scored a little better than four on the asset bench; the visual stage takes 1.5x as long.
    offsets: tuple[float, ...] = setting(
        (-30.0, -20.0, -10.0, 10.0, 20.0, 30.0),
        "azimuth offsets of the generated views, each in [-180, 180]",
        minimum=-180,
        maximum=180,
        min_items=1,
    )
    elevation_deg: float = setting(0.0, "pitch offset of every view", unit="deg", minimum=-90, maximum=90)
    clip_length: int = setting(21, "frames per generated clip (SV4D 2.0: 21)", minimum=2)
    decay: float = setting(
        0.02, "k: a frame's generated-view weight is w_min + (1 - w_min) exp(-k (t - t0)) (App. A.5)", minimum=0
    )
    min_weight: float = setting(0.0, "w_min, the floor of that weight", minimum=0, maximum=1)
    silhouette_alpha: float = setting(
        0.01, "opacity above which a (blurred) pixel is inside the silhouette", exclusive_minimum=0, exclusive_maximum=1
    )
    silhouette_blur: float = setting(1.0, "Gaussian sigma applied to alpha before thresholding", minimum=0)
    depth_spread: float = setting(0.5, "half-range of a cross-section centre's depth / its half-width", minimum=0)
    sample_spacing: float = setting(2.0, "target-image spacing of the depth hypotheses", exclusive_minimum=0, maximum=4)
    max_samples: int = setting(8, "depth hypotheses per view at most", minimum=1)
    # 0.05 follows the plume's relief better than 0.1 there
    depth_radius: float = setting(
        0.05,
        "Gaussian radius of the point-depth interpolation where a frame has its own points, x max(H, W)",
        exclusive_minimum=0,
    )
    # frame 0's 100-300 points are sparse: a narrower radius follows their noise
    initial_depth_radius: float = setting(
        0.1,
        "the same radius where the depths come from the initial points, x max(H, W)",
        exclusive_minimum=0.0,
    )
    depth_prior: float = setting(
        1.0, "weight of the centre's depth against the points (sum of Gaussian weights)", exclusive_minimum=0
    )

    def __post_init__(self):
        check_settings(self)


@dataclass(frozen=True)
class Views:
    """Novel views: ``images``, ``alpha`` (T,V,H,W) in [0,1]; cameras ``c2w`` (T,V,4,4); ``offsets`` (V,) deg."""

    images: np.ndarray
    alpha: np.ndarray
    c2w: np.ndarray
    offsets: np.ndarray


# ---------------------------------------------------------------------------------------------
# Poses, clips, weights (App. A.4-A.5)
# ---------------------------------------------------------------------------------------------
def orbit_pose(c2w: np.ndarray, centre: np.ndarray, azimuth_deg: float, elevation_deg: float = 0.0) -> np.ndarray:
    """Camera ``c2w`` (4,4) turned about the world point ``centre`` (3,) (App. A.4).

    World-space rotation dR = R_y(azimuth) R_x(elevation): R_t = dR R_0, t_t = dR (t_0 - c) + c.
    Positive azimuth turns a camera on the +z axis towards +x. Returns (4,4).
    """
    phi, theta = math.radians(azimuth_deg), math.radians(elevation_deg)
    ry = np.array([[math.cos(phi), 0.0, math.sin(phi)], [0.0, 1.0, 0.0], [-math.sin(phi), 0.0, math.cos(phi)]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, math.cos(theta), -math.sin(theta)], [0.0, math.sin(theta), math.cos(theta)]])
    d_r = ry @ rx
    c2w = np.asarray(c2w, np.float64)
    centre = np.asarray(centre, np.float64)
    out = np.eye(4)
    out[:3, :3] = d_r @ c2w[:3, :3]
    out[:3, 3] = d_r @ (c2w[:3, 3] - centre) + centre
    return out


def clips(total: int, length: int = 21) -> list[tuple[int, int]]:
    """Clips ``(first, last)`` (both inclusive) of ``length`` frames covering frames 0 .. total-1.

    Neighbouring clips share one frame: the last frame of a clip is the first, the conditioning
    frame, of the next (``clips(64) == [(0, 20), (20, 40), (40, 60), (60, 63)]``); the last clip
    may be shorter. ``total = 0`` gives no clips.
    """
    if length < 2:
        raise ValueError(f"clips: length = {length}: expected >= 2 (clips overlap by one frame)")
    if total < 0:
        raise ValueError(f"clips: total = {total}: expected >= 0")
    out, first = [], 0
    while total > 0:
        last = min(first + length - 1, total - 1)
        out.append((first, last))
        if last == total - 1:
            break
        first = last
    return out


def frame_weights(total: int, length: int = 21, decay: float = 0.02, min_weight: float = 0.0) -> np.ndarray:
    """Loss weight of every frame's generated views (App. A.5), (total,) float32 in [min_weight, 1].

    ``w_t = w_min + (1 - w_min) exp(-k (t - t0))``, t0 the first frame of the clip that frame t
    belongs to (a frame shared by two clips belongs to the clip it starts: weight 1).
    """
    if not 0.0 <= min_weight <= 1.0 or decay < 0:
        raise ValueError(f"frame_weights: decay = {decay} (>= 0), min_weight = {min_weight} (in [0, 1])")
    t0 = np.zeros(total, np.int64)
    for first, last in clips(total, length):
        t0[first : last + 1] = first  # a later clip overwrites the frame it shares with this one
    t = np.arange(total)
    return (min_weight + (1.0 - min_weight) * np.exp(-decay * (t - t0))).astype(np.float32)


def views_file(views: Views, config: ViewsConfig, backend: str) -> tuple[dict, dict]:
    """The datasets and attributes of ``views.h5`` (formats: io/formats.py): the views, their cameras and loss weights."""
    total = len(views.images)
    weights = np.repeat(
        frame_weights(total, config.clip_length, config.decay, config.min_weight)[:, None], len(config.offsets), axis=1
    )
    datasets = {
        "images": views.images,
        "alpha": views.alpha,
        "c2w": views.c2w,
        "azimuth_deg": np.asarray(config.offsets, np.float32),
        "weights": weights.astype(np.float32),
    }
    return datasets, {"backend": backend, "clip_length": config.clip_length, "elevation_deg": config.elevation_deg}
