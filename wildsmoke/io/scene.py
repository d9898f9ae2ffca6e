"""Reading what the particle stages fit (wildsmoke.particles.gaussians.Supervision) from the stage results."""

import os

import numpy as np

from wildsmoke.io.h5 import read_attrs, read_h5
from wildsmoke.particles.gaussians import Supervision, Switches, build_supervision

DEFAULT_FPS = 24.0  # a frame folder has no frame rate; DESIGN.md's synthetic clips are 24 fps


def read_supervision(
    smoke: str | os.PathLike,
    frames: str | os.PathLike,
    cameras: str | os.PathLike,
    views: str | os.PathLike | None,
    train: int,
    switches: Switches,
) -> tuple[Supervision, float]:
    """The training frames' supervision and the clip's fps from smoke.h5, frames.h5, cameras.h5 and views.h5."""
    smoke_images, alpha = read_h5(smoke, "smoke", "alpha")
    video = None if switches.extraction else read_h5(frames, "frames")[0]  # only the ablation without extraction fits the video
    c2w, K = read_h5(cameras, "c2w", "K")
    if len(c2w) < train or len(smoke_images) < train:
        raise ValueError(
            f"{cameras}: {len(c2w)} cameras and {smoke}: {len(smoke_images)} frames; expected at least frames.train = {train}"
        )
    view_arrays = None
    if views is not None and switches.multiview:
        images, view_alpha, view_c2w, weights = read_h5(views, "images", "alpha", "c2w", "weights")
        view_arrays = {"images": images, "alpha": view_alpha, "c2w": view_c2w, "weights": weights}
    fps = read_attrs(frames).get("fps") or DEFAULT_FPS
    sup = build_supervision(
        smoke_images, alpha, video, c2w.astype(np.float32), K.astype(np.float32), train, switches, view_arrays
    )
    return sup, float(fps)
