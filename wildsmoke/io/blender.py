"""The asset as a Blender scene: the job Blender runs (``blender_scene.py``), and the check of its renders.

Blender is z up, the asset y up: world points map by ``Y_UP_TO_Z_UP`` (+90 deg about x), the
volume objects carry that rotation and the camera's matrix is premultiplied by it. The asset's
cameras are OpenGL camera-to-world (x right, y up, looking along -z), Blender's convention too.
Focal and principal point become a lens in mm on a SENSOR_WIDTH_MM wide sensor (horizontal fit)
and shifts in units of the image width.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np

BLENDER_ENV = "BLENDER"  # the Blender executable, when not ``blender`` on PATH
SCENE_SCRIPT = Path(__file__).with_name("blender_scene.py")
Y_UP_TO_Z_UP = np.array([[1.0, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1]])  # (x, y, z) -> (x, -z, y)
SENSOR_WIDTH_MM = 36.0
PEAK_OPTICAL_DEPTH = 3.0  # the material's extinction makes the first frame's densest column (along y) this deep
SILHOUETTE_ALPHA = 0.1  # a pixel is smoke where the opacity exceeds this
PIXEL_FLOOR = 1  # the union of two silhouettes counts at least this many pixels (empty: IoU 0)


def blender_cameras(c2w: np.ndarray, k: np.ndarray, width: int, height: int) -> list[dict]:
    """Per frame, Blender's camera: ``matrix_world`` (4,4 nested lists, z up), ``lens_mm``, ``shift_x``, ``shift_y``.

    ``c2w`` (T,4,4) OpenGL camera-to-world in the y-up world, ``k`` (T,3,3) px of ``width`` x ``height``.
    """
    cameras = []
    for pose, intrinsics in zip(np.asarray(c2w, np.float64), np.asarray(k, np.float64)):
        fx, cx, cy = intrinsics[0, 0], intrinsics[0, 2], intrinsics[1, 2]
        cameras.append(
            {
                "matrix_world": (Y_UP_TO_Z_UP @ pose).tolist(),
                "lens_mm": float(fx * SENSOR_WIDTH_MM / width),
                "sensor_width_mm": SENSOR_WIDTH_MM,
                "shift_x": float((0.5 * width - cx) / width),  # the axis right of centre: the frame shifts left
                "shift_y": float((cy - 0.5 * height) / width),  # pixel rows run down, Blender's y up
            }
        )
    return cameras


def silhouette_iou(alpha: np.ndarray, other: np.ndarray) -> float:
    """Intersection over union of the pixels where the opacities ``alpha`` and ``other`` (H,W) exceed SILHOUETTE_ALPHA."""
    a, b = np.asarray(alpha) > SILHOUETTE_ALPHA, np.asarray(other) > SILHOUETTE_ALPHA
    return float((a & b).sum() / max(int((a | b).sum()), PIXEL_FLOOR))


def find_blender() -> str:
    """The Blender executable: $BLENDER, else ``blender`` on PATH; a RuntimeError saying how to get one."""
    found = os.environ.get(BLENDER_ENV) or shutil.which("blender")
    if not found:
        raise RuntimeError(
            f"Blender not found: install Blender 3.4 or newer (blender.org, or apt-get install blender) and put "
            f"`blender` on PATH, or set {BLENDER_ENV} to the executable"
        )
    return found


def run_blender(job: dict, folder: str | os.PathLike, blender: str | None = None) -> dict:
    """Write ``job`` to ``folder/job.json``, run Blender headless on it, return what Blender read back
    (``job['inspection']``, JSON). A failed run raises RuntimeError with Blender's last output lines."""
    job_path = Path(folder) / "job.json"
    job_path.write_text(json.dumps(job, indent=1))
    blender = blender or find_blender()
    command = [blender, "-b", "--factory-startup", "--python-exit-code", "1", "--python", str(SCENE_SCRIPT), "--", str(job_path)]
    try:
        run = subprocess.run(command, capture_output=True, text=True)
    except OSError as error:
        raise RuntimeError(f"cannot run Blender {blender!r} ({error})") from error
    if run.returncode != 0 or not Path(job["inspection"]).exists():
        tail = "\n".join((run.stdout + run.stderr).splitlines()[-20:])
        raise RuntimeError(f"Blender ({blender}) failed building {job['blend']} (exit status {run.returncode}):\n{tail}")
    return json.loads(Path(job["inspection"]).read_text())


def scene_job(
    folder: str | os.PathLike,
    cameras: list[dict],
    volumes: list[dict],
    fps: float,
    render_size: tuple[int, int],
    render_frames: list[int],
    extinction: float,
    samples: int,
    threads: int,
) -> dict:
    """The job ``blender_scene.py`` runs: files under ``folder`` (scene.blend, renders/, inspection.json).

    ``volumes``: [{name, first_file (absolute), saved_file (as the .blend stores it), files, frame_start
    (Blender frame, 1 = asset frame 0), frames_per_file (video frames between two files), render}];
    ``render_frames`` Blender frames; ``render_size`` (width, height) px; ``fps`` > 0 frames per second.
    """
    folder = Path(folder).resolve()
    fps_integer = max(1, round(fps))
    return {
        "blend": str(folder / "scene.blend"),
        "renders": str(folder / "renders"),
        "inspection": str(folder / "inspection.json"),
        "cameras": cameras,
        "volumes": volumes,
        "fps_integer": fps_integer,
        "fps_base": fps_integer / fps,  # Blender's rate is fps / fps_base
        "render_size": list(render_size),
        "render_frames": render_frames,
        "extinction": extinction,
        "samples": samples,
        "threads": threads,
    }


PREVIEW_LONG_SIDE = 128  # px of the renders' long side
PREVIEW_SAMPLES = 32  # Cycles samples a pixel
PREVIEW_FRAMES = 3  # rendered frames: first, middle and last of the reconstruction


def build_scene(
    folder: str | os.PathLike,
    grid,
    cameras,
    input_frames: np.ndarray,
    sequences: dict[str, dict],
    threads: int = 1,
    blender: str | None = None,
) -> tuple[dict, np.ndarray]:
    """Build ``folder/scene.blend`` with Blender and check its renders against our own renderer.

    ``grid``: the asset's :class:`~wildsmoke.io.asset.Grid`; ``cameras`` its AssetCameras;
    ``input_frames`` (T,H,W,3) in [0,1]; ``sequences`` {name: {first_file, saved_file, files, frame_start
    (Blender frame), frames_per_file}} (:func:`scene_job`), ``reconstruction`` among them (the one rendered).
    Returns (report, preview (rows, 3 panels) RGB in [0,1]): the report holds what Blender read back and,
    per rendered frame, the IoU of the Cycles silhouette with :func:`render_density`'s at the same extinction.
    """
    import cv2

    from wildsmoke.core.geometry import scale_intrinsics
    from wildsmoke.render.volume import column_extinction, render_density

    folder = Path(folder)
    (folder / "renders").mkdir(parents=True, exist_ok=True)
    scale = PREVIEW_LONG_SIDE / max(cameras.width, cameras.height)
    size = max(1, round(cameras.width * scale)), max(1, round(cameras.height * scale))
    extinction = column_extinction(np.asarray(grid.density[0], np.float64), grid.voxel_size, PEAK_OPTICAL_DEPTH, axis=1)
    frames = len(grid.density)
    shown = sorted({0, (frames - 1) // 2, frames - 1})[:PREVIEW_FRAMES]
    volumes = [{"name": name, **entry, "render": name == "reconstruction"} for name, entry in sequences.items()]
    job = scene_job(
        folder,
        blender_cameras(cameras.c2w[:frames], cameras.K[:frames], cameras.width, cameras.height),
        volumes,
        cameras.fps,
        size,
        [t + 1 for t in shown],
        extinction,
        PREVIEW_SAMPLES,
        threads,
    )
    found = run_blender(job, folder, blender)
    k_render = scale_intrinsics(np.asarray(cameras.K, np.float64), (cameras.height, cameras.width), (size[1], size[0]))
    rows, overlap = [], {}
    for t in shown:
        rendered = cv2.imread(f"{job['renders']}/frame_{t + 1:04d}.png", cv2.IMREAD_UNCHANGED)
        if rendered is None or rendered.shape != (size[1], size[0], 4):
            raise RuntimeError(f"{job['renders']}/frame_{t + 1:04d}.png: Blender's render is missing or not RGBA {size}")
        rgba = rendered[..., [2, 1, 0, 3]].astype(np.float32) / 255.0
        _, ours = render_density(
            grid.density[t], grid.origin, grid.voxel_size, extinction, cameras.c2w[t], k_render[t], size[1], size[0]
        )
        overlap[t] = silhouette_iou(rgba[..., 3], ours)
        frame = cv2.resize(np.asarray(input_frames[t], np.float32), size, interpolation=cv2.INTER_AREA)
        over_grey = rgba[..., :3] * rgba[..., 3:] + 0.25 * (1.0 - rgba[..., 3:])
        silhouettes = np.stack([rgba[..., 3] > SILHOUETTE_ALPHA, ours > SILHOUETTE_ALPHA, np.zeros(ours.shape, bool)], -1)
        rows.append(np.concatenate([frame, over_grey, silhouettes.astype(np.float32)], axis=1))
    report = {
        "blender": found,
        "extinction_per_density": extinction,
        "render_size": list(size),
        "silhouette_iou": {str(t): iou for t, iou in overlap.items()},
        "silhouette_alpha": SILHOUETTE_ALPHA,
    }
    return report, np.concatenate(rows, axis=0)
