"""What a person looks at beside a simulation: its states rendered from the camera of frame 0 and from the top.

Pure numpy / torch (the renders are :func:`wildsmoke.render.volume.render_density`).
"""

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from wildsmoke.core.geometry import scale_intrinsics
from wildsmoke.core.preview import letterbox, strip
from wildsmoke.render.volume import column_extinction, render_density
from wildsmoke.simulate.scenarios import Scenario, top_view

PREVIEW_FRAMES = 48  # states shown in each MP4
PREVIEW_LONG_SIDE = 256  # px of the camera render's long side
PREVIEW_PEAK_OPTICAL_DEPTH = 3.0  # the start state's densest column (along z) is this opaque in the preview
BRIGHTNESS_FLOOR = 1e-6  # camera renders are divided by their maximum, floored here (an empty render stays black)


def camera_previews(
    density: np.ndarray,
    origin: np.ndarray,
    voxel: float,
    c2w: np.ndarray,
    k: np.ndarray,
    width: int,
    height: int,
    shown: np.ndarray,
    progress: Callable[[int], object] | None = None,
) -> np.ndarray:
    """The states ``density[shown]`` (S,X,Y,Z) rendered from camera ``c2w`` (4,4), ``k`` (3,3) px of ``width`` x ``height``.

    Rendered at PREVIEW_LONG_SIDE px on the long side, with an extinction that makes the start
    state's densest column PREVIEW_PEAK_OPTICAL_DEPTH deep, then divided by the renders' maximum:
    (len(shown), h, w) in [0, 1]. ``progress(1)`` is called after each render.
    """
    scale = PREVIEW_LONG_SIDE / max(width, height)
    size = max(1, round(width * scale)), max(1, round(height * scale))
    k_preview = scale_intrinsics(np.asarray(k, np.float64), (height, width), (size[1], size[0]))
    sigma = column_extinction(density[0], voxel, PREVIEW_PEAK_OPTICAL_DEPTH, axis=2)
    renders = []
    for s in shown:
        renders.append(render_density(density[s], origin, voxel, sigma, c2w, k_preview, size[1], size[0])[0])
        if progress is not None:
            progress(1)
    renders = np.stack(renders)
    return renders / max(float(renders.max()), BRIGHTNESS_FLOOR)


class Previews(NamedTuple):
    """A run's previews: ``camera`` (S,h,w) and ``top`` (S,Y,X) in [0, 1], both at ``fps``; ``strip`` the two side by side."""

    camera: np.ndarray
    top: np.ndarray
    fps: float
    strip: np.ndarray


def simulation_previews(
    result: dict,
    scenario: Scenario,
    shown: np.ndarray,
    c2w: np.ndarray,
    k: np.ndarray,
    width: int,
    height: int,
    fps: float,
    progress: Callable[[int], object] | None = None,
) -> Previews:
    """The states ``shown`` of a :func:`wildsmoke.simulate.scenarios.run` result from camera ``c2w``, ``k`` and from the top.

    The MP4s play in the simulation's own time: ``fps`` is the video's, scaled by the states shown
    per simulated frame. ``progress(1)`` is called after each camera render.
    """
    density, origin, voxel = result["density"], result["origin"], result["voxel_size"]
    camera = camera_previews(density, origin, voxel, c2w, k, width, height, shown, progress)
    top = top_view(density[shown], scenario.obstacle)
    preview_fps = fps * (len(shown) - 1) / (scenario.steps * scenario.dt)
    return Previews(camera, top, preview_fps, strip([camera, letterbox(top, *camera.shape[1:])]))
