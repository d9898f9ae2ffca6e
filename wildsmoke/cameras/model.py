"""Cameras and initial smoke points for every frame of a clip (paper Sec. 3.2, App. A.2-A.3).

Pure numpy / scipy / OpenCV, no file I/O: the caller reads ``geometry.h5`` (the geometry stage's
import of ``dust3r.npz``) or ``info.json``.

Output (:class:`Cameras`): per frame ``c2w (T,4,4)`` camera-to-world in the OpenGL convention
(x right, y up, the camera looks along -z), ``K (T,3,3)`` in pixels of the working size
``(W,H)`` with pixel ``(col j, row i)`` covering ``[j, j+1) x [i, i+1)`` (so its centre is at
``j + 0.5``, and ``cx = W/2`` is the image centre; DUSt3R's pointmaps and the ground truth use
the same convention), and initial smoke points ``points (N,3)``, ``min_points <= N <= max_points``
(100-300 by default); the DUSt3R backend also gives ``frame_points``, each frame's own smoke
surface points from its pointmap (the views stage takes its depths from them). Project a world
point ``X`` with ``x_c = R^T (X - C)``, ``u = fx x_c/(-z_c) + cx``, ``v = cy - fy y_c/(-z_c)``.

World unit (every backend): the world is translated so that the smoke points' centroid is the
origin, rotated so that +y is up, and scaled so that the mean distance from the camera centres
to the origin is 1.0. "Up" is the direction perpendicular to all the cameras' x axes (exact
for cameras without roll that pan or orbit, like a person filming or a drone); when the x
axes span less than ~10 deg (static or almost static camera) or ``level_world`` is off, the
input world's up is kept (DUSt3R / builtin: the up of camera 0 after the ``F`` flip;
transforms: the calibrated world's +y). Camera 0 is then turned about y to look towards -z.
The similarity applied is returned as ``Cameras.source_to_world``.

Backends: :func:`from_dust3r` (import a DUSt3R global alignment), :func:`from_transforms`
(calibrated NeRF-style cameras), :func:`builtin` (structure from motion on the background,
then the smoke from its masks). :func:`evaluate_cameras` and :func:`plot_cameras`
report and draw the result.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from wildsmoke.settings import check_settings, setting


@dataclass(frozen=True)
class CameraConfig:
    """Settings of the camera stage (``cameras:`` in the config)."""

    # -- points (all backends)
    min_points: int = setting(100, "fewest initial smoke points", minimum=1)
    max_points: int = setting(300, "most initial smoke points", maximum=100000)
    target_points: int = setting(200, "what the voxel-size bisection aims for", minimum=1)
    mask_threshold: float = setting(0.5, "a mask value above this is smoke", exclusive_minimum=0, exclusive_maximum=1)
    point_frames: int = setting(
        1,
        "points describe the first n frames (frame 0, the reference mask's, by default); 0 = all",
        minimum=0,
    )
    min_occupancy: float = setting(
        0.5, "downsampling drops voxels with fewer points than this x the median voxel count", minimum=0, maximum=1
    )
    # background seen through a mask gives such points
    outlier_factor: float = setting(
        3.0,
        "drop points farther than this x the 90th-percentile distance from the median point",
        minimum=1,
    )
    # relaxed to 0.5 while fewer than min_points remain
    consistency_vote: float = setting(
        0.9,
        "keep a point inside the (dilated) masks in this share of the frames that see it; 0 = off",
        minimum=0,
        maximum=1,
    )
    consistency_dilate: float = setting(0.0, "mask dilation for that check, fraction of max(W,H)", minimum=0, maximum=0.5)
    level_world: bool = setting(True, 'level "up" from the cameras\' x axes (wildsmoke/cameras/model.py)')
    seed: int = setting(0, "random generator seed (subsampling, jitter)", minimum=0)

    # -- from_dust3r
    conf_steps: int = setting(6, "fallback: halve (geometry.conf_threshold - 1) this many times", minimum=0, maximum=20)
    frame_points: int = setting(400, "most surface points kept per frame (random subset); 0 = none", minimum=0, maximum=100000)

    # -- from_transforms / single-view fallback
    single_view_depth: float = setting(
        0.0, "smoke depth (source world units) when one view cannot triangulate it; 0 = automatic", minimum=0
    )

    # -- builtin: structure from motion by COLMAP (cameras/colmap.py)
    max_keyframes: int = setting(64, "frames used for structure from motion (evenly spaced)", minimum=3)
    feature_size: int = setting(256, "long side (px) frames are upscaled to for SIFT", minimum=64, maximum=4096)
    sift_features: int = setting(1500, "SIFT features per keyframe", minimum=50, maximum=20000)
    sift_contrast: float = setting(
        0.02, "SIFT contrast threshold (COLMAP's peak threshold x 3)", exclusive_minimum=0, maximum=0.1
    )
    mask_dilate: float = setting(0.03, "smoke mask dilation before detection, fraction of max(W,H)", minimum=0, maximum=0.5)
    border: float = setting(0.02, "keypoints nearer the image border are dropped, fraction of max(W,H)", minimum=0.0, maximum=0.5)
    ratio_test: float = setting(0.8, "Lowe's ratio", exclusive_minimum=0, exclusive_maximum=1)
    colmap_runs: int = setting(
        5, "COLMAP mappings (seeds seed, seed+1, ..): the median-focal model is kept", minimum=1, maximum=50
    )
    focal_prior: float = setting(1.2, "focal the adjustment starts from, x max(W,H) (COLMAP's default)", exclusive_minimum=0)
    focal_min: float = setting(0.5, "smallest focal accepted or tried by the fallback, x max(W,H)", exclusive_minimum=0)
    focal_max: float = setting(
        3.0, "largest focal accepted or tried by the fallback, x max(W,H), > focal_min", exclusive_minimum=0.0
    )
    # -- builtin: rotation-only fallback (no reconstruction: pure rotation, static camera)
    ransac_px: float = setting(
        1.0, "fallback: homography RANSAC threshold, px of the working size", unit="px", exclusive_minimum=0
    )
    min_matches: int = setting(15, "fallback: fewest matches for a keyframe step's homography", minimum=8)
    fallback_focal: float = setting(1.2, "focal when it cannot be observed (static camera), x max(W,H)", exclusive_minimum=0.0)
    # -- builtin / transforms: smoke points from the masks
    axis_views: int = setting(32, "most views used to triangulate the smoke's axis (evenly spaced)", minimum=2)
    silhouette_shrink: float = setting(
        0.5, "fill only this inner fraction of each silhouette chord", exclusive_minimum=0, maximum=1
    )
    strict: bool = setting(False, "builtin: raise ValueError on degenerate motion instead of the fallback")
    # -- builtin: per-pixel depth of the background (cameras/stereo.py), for the depth reveal
    stereo_size: int = setting(
        128,
        "builtin: long side the plane sweep runs at (its depth upsampled to the working size); 0 = no sweep",
        unit="px",
        minimum=0,
    )

    def __post_init__(self):
        check_settings(self)
        if not self.min_points <= self.target_points <= self.max_points:
            raise ValueError(
                f"CameraConfig: need min_points <= target_points <= max_points, got "
                f"{self.min_points}, {self.target_points}, {self.max_points}"
            )


@dataclass
class Cameras:
    """Per-frame cameras and the initial smoke points, in the normalised world (module docs).

    c2w (T,4,4) OpenGL camera-to-world; K (T,3,3) px of the working size; points (N,3);
    width, height: the working size (px); backend: "dust3r" | "transforms" | "builtin";
    notes: warnings and fallbacks taken, in words; source_to_world (4,4): the similarity
    ``x_world = s R x_source + t`` applied to the backend's own world (after the F flip for
    DUSt3R); frame_points: per frame (P_t,3) smoke surface points measured in that frame
    (DUSt3R pointmaps), or None when the backend measures no per-frame depth; depth: (T,H,W)
    float32 each working pixel's depth along its camera's view axis (world units) from the
    pointmaps (smoke surface or background, whichever DUSt3R saw), NaN where not confident, or
    None likewise.
    """

    c2w: np.ndarray
    K: np.ndarray
    points: np.ndarray
    width: int
    height: int
    backend: str
    notes: list[str] = field(default_factory=list)
    source_to_world: np.ndarray = field(default_factory=lambda: np.eye(4))
    frame_points: list[np.ndarray] | None = None
    depth: np.ndarray | None = None


# The CameraConfig fields each backend reads (tests/test_cameras.py follows the calls from each
# backend's entry and holds these equal): the cameras rule passes a scene only its backend's, so
# a setting of another backend does not rerun its cameras.
_POINTS = ("min_points", "max_points", "target_points", "mask_threshold", "point_frames", "min_occupancy", "seed")
_CONSISTENCY = ("consistency_vote", "consistency_dilate")
BACKEND_SETTINGS: dict[str, frozenset[str]] = {
    "dust3r": frozenset(_POINTS + _CONSISTENCY + ("frame_points", "outlier_factor", "level_world", "conf_steps")),
    "transforms": frozenset(_POINTS + _CONSISTENCY + ("single_view_depth", "axis_views", "silhouette_shrink")),
    "builtin": frozenset(f.name for f in fields(CameraConfig)) - {"frame_points", "outlier_factor", "conf_steps"},
}


# The module of each backend that wildsmoke/cameras/backends.py dispatches to: a scene's cameras
# code digest follows only its own backend's (rules/common.smk cameras_digest).
CAMERA_BACKEND_MODULES = {
    "dust3r": "wildsmoke.cameras.dust3r",
    "transforms": "wildsmoke.cameras.transforms",
    "builtin": "wildsmoke.cameras.sfm",
}


def backend_settings(backend: str, section: dict) -> dict:
    """The settings of config section ``cameras`` (``section``) that ``backend`` reads (:data:`BACKEND_SETTINGS`)."""
    return {k: v for k, v in section.items() if k in BACKEND_SETTINGS[backend]}
