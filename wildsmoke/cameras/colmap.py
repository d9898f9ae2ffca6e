"""Structure from motion by COLMAP (pycolmap, from the package index): keyframe poses and one focal.

COLMAP's SIFT on the background (the dilated smoke masks and a border masked out), exhaustive
matching with two-view geometric verification, and its incremental mapper, whose bundle
adjustments refine one focal for the whole clip (a SIMPLE_PINHOLE camera, principal point at the
image centre), run several times on the same matches (:func:`_consensus`). It replaced a
hand-written SfM whose focal stayed near its prior: on eight scenes made with wide, default and
long lenses the median focal error went from 23% to 7% (bench/results/focal_calibration.md).

Frames and masks go through PNG files in a temporary folder, which COLMAP reads.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from wildsmoke.cameras.model import CameraConfig

# Fewest keyframes a reconstruction must register to be used (COLMAP's own default is 10,
# which a short clip's keyframes may not reach).
MIN_MODEL_KEYFRAMES = 3
# Registration thresholds below COLMAP's defaults (30 PnP inliers, 100 for the initial pair, 15
# matches a pair): at 128-256 px with the smoke masked out, keyframes with fewer features split
# the clip into several models (bench/results/focal_calibration.md, scenes made for it).
MIN_PNP_INLIERS = 15
MIN_INIT_INLIERS = 50
MIN_PAIR_MATCHES = 10
# Models registering at least this share of the most any run registers take part in the consensus.
CONSENSUS_SHARE = 0.9
# COLMAP's log level while it runs: errors only (its INFO and WARNING lines run to thousands).
COLMAP_LOG_LEVEL = 2


@dataclass(frozen=True)
class Reconstruction:
    """The model kept (:func:`_consensus`): ``registered (K,)`` bool, ``c2w (K,4,4)`` OpenCV
    camera-to-world (identity where not registered), ``focal`` px of the frames given, its
    ``points`` (3D points), their median distance ``scene_depth`` from the mean camera centre
    (COLMAP's units), the mean ``error_px`` (reprojection error, px of the frames given) and
    ``run_focals``: the focal (px) of every run's largest model, in run order (their spread
    shows how well the clip observes the focal)."""

    registered: np.ndarray
    c2w: np.ndarray
    focal: float
    points: int
    scene_depth: float
    error_px: float
    run_focals: tuple[float, ...]


def feature_frame_size(height: int, width: int, config: CameraConfig) -> tuple[int, int]:
    """(W, H) px frames are brought to for SIFT: upscaled so the long side is ``feature_size``,
    never downscaled."""
    upscale = max(1.0, config.feature_size / max(height, width))
    return int(round(width * upscale)), int(round(height * upscale))


def _focal_px(model) -> float:
    """The focal (px of the images COLMAP read) of a model's one SIMPLE_PINHOLE camera."""
    return float(next(iter(model.cameras.values())).params[0])


def background_masks(smoke: np.ndarray, config: CameraConfig) -> np.ndarray:
    """(K,H,W) uint8, 255 where COLMAP may detect features: outside the smoke masks (K,H,W) bool
    dilated by ``mask_dilate`` x max(H,W) and inside a border of ``border`` x max(H,W)."""
    height, width = smoke.shape[1:]
    side = max(height, width)
    dilate = int(round(config.mask_dilate * side))
    kernel = np.ones((2 * dilate + 1, 2 * dilate + 1), np.uint8)
    border = int(round(config.border * side))
    out = np.empty(smoke.shape, np.uint8)
    for i, mask in enumerate(smoke):
        grown = cv2.dilate(mask.astype(np.uint8), kernel) if dilate > 0 else mask.astype(np.uint8)
        out[i] = np.where(grown > 0, 0, 255)
        if border > 0:
            out[i, :border], out[i, -border:], out[i, :, :border], out[i, :, -border:] = 0, 0, 0, 0
    return out


def _write_inputs(root: Path, frames: np.ndarray, smoke: np.ndarray, config: CameraConfig, size: tuple[int, int]) -> list[str]:
    """Frames (K,H,W,3) in [0,1] and their background masks as PNGs at ``size`` (W,H) under
    ``root``/images and ``root``/masks (COLMAP's naming: image.png -> image.png.png); the names."""
    images, masks = root / "images", root / "masks"
    images.mkdir()
    masks.mkdir()
    names = [f"{i:05d}.png" for i in range(len(frames))]
    for name, frame, mask in zip(names, frames, background_masks(smoke, config)):
        rgb = np.clip(np.asarray(frame, np.float32) * 255.0 + 0.5, 0, 255).astype(np.uint8)
        cv2.imwrite(str(images / name), cv2.resize(rgb, size, interpolation=cv2.INTER_CUBIC)[..., ::-1])
        cv2.imwrite(str(masks / f"{name}.png"), cv2.resize(mask, size, interpolation=cv2.INTER_NEAREST))
    return names


def _features_and_matches(pycolmap, root: Path, names: list[str], config: CameraConfig) -> Path:
    """SIFT of every image into a new database, one shared SIMPLE_PINHOLE camera starting at
    ``focal_prior``, exhaustive matching with geometric verification; the database's path."""
    database = root / "database.db"
    reader = pycolmap.ImageReaderOptions()
    reader.camera_model = "SIMPLE_PINHOLE"
    reader.mask_path = str(root / "masks")
    reader.default_focal_length_factor = config.focal_prior
    extraction = pycolmap.FeatureExtractionOptions()
    extraction.num_threads = 1
    extraction.use_gpu = False
    extraction.sift.max_num_features = config.sift_features
    extraction.sift.peak_threshold = config.sift_contrast / 3.0
    pycolmap.extract_features(
        database,
        root / "images",
        names,
        camera_mode=pycolmap.CameraMode.SINGLE,
        reader_options=reader,
        extraction_options=extraction,
    )
    matching = pycolmap.FeatureMatchingOptions()
    matching.num_threads = 1
    matching.use_gpu = False
    matching.sift.max_ratio = config.ratio_test
    pycolmap.match_exhaustive(database, matching_options=matching)
    return database


def _largest_model(database: Path, seed: int, count: int) -> Path | None:
    """The mapping process's work: COLMAP's incremental mapping on ``database`` (beside the images
    folder) seeded by ``seed``, on one thread; its model registering most images, written beside
    ``database`` as ``model_SEED``: that folder, or None."""
    import pycolmap

    pycolmap.logging.minloglevel = COLMAP_LOG_LEVEL
    root = database.parent
    mapping = pycolmap.IncrementalPipelineOptions()
    mapping.num_threads = 1
    mapping.random_seed = seed
    mapping.min_model_size = min(MIN_MODEL_KEYFRAMES, count)
    mapping.min_num_matches = MIN_PAIR_MATCHES
    mapping.mapper.abs_pose_min_num_inliers = MIN_PNP_INLIERS
    mapping.mapper.init_min_num_inliers = MIN_INIT_INLIERS
    pycolmap.set_random_seed(seed)
    output = root / f"sparse_{seed}"
    output.mkdir()
    own = shutil.copyfile(database, output / database.name)  # SQLite opened by mappings at once fails at times
    models = pycolmap.incremental_mapping(own, root / "images", output, mapping)
    if not models:
        return None
    written = root / f"model_{seed}"
    written.mkdir()
    max(models.values(), key=lambda m: m.num_reg_images()).write(written)
    return written


def _mapping_process(database: Path, seed: int, count: int) -> Path | None:
    """:func:`_largest_model` in a Python process of its own
    (``python -m wildsmoke.cameras.colmap DATABASE SEED COUNT``); the folder its model is written to, or None.

    Mappings in threads of one process share COLMAP's state: on a 64-frame 128 px clip, five at
    once gave other models from one run to the next (focals 0.84-1.30 x the width for the same
    seed; bench/results/colmap_processes.md), one after the other always the same.
    """
    command = [sys.executable, "-m", "wildsmoke.cameras.colmap", str(database), str(seed), str(count)]
    run = subprocess.run(command, capture_output=True, text=True)
    if run.returncode != 0:
        raise RuntimeError(f"cameras: COLMAP's mapping (seed {seed}) failed: {run.stderr.strip()[-2000:]}")
    written = run.stdout.strip()
    return Path(written) if written else None


def _consensus(models: list, count: int):
    """Of the models registering at least ``CONSENSUS_SHARE`` of the most any registers (and
    ``MIN_MODEL_KEYFRAMES``), the one with the median focal; None when none does."""
    most = max((m.num_reg_images() for m in models), default=0)
    kept = [m for m in models if m.num_reg_images() >= max(CONSENSUS_SHARE * most, min(MIN_MODEL_KEYFRAMES, count))]
    if not kept:
        return None
    kept.sort(key=_focal_px)
    return kept[(len(kept) - 1) // 2]


def reconstruct(frames: np.ndarray, smoke: np.ndarray, config: CameraConfig, threads: int = 1) -> Reconstruction | None:
    """COLMAP's reconstruction of keyframes (K,H,W,3) float RGB in [0,1] with smoke masks
    (K,H,W) bool; None when no model registers ``MIN_MODEL_KEYFRAMES`` keyframes.

    Frames are upscaled (bicubic) so the long side is ``feature_size`` px, SIFT keeps at most
    ``sift_features`` per frame (peak threshold ``sift_contrast`` / 3, COLMAP's convention of
    three scales an octave), matches pass Lowe's ``ratio_test``, the focal starts at
    ``focal_prior`` x max(W,H). The mapping runs ``colmap_runs`` times (seeds ``seed``, ``seed``
    + 1, ...) on the same matches: where the focal is weakly observed each run settles
    elsewhere, and the median-focal model (:func:`_consensus`) is kept. ``threads``: how many
    mappings run at once, each in a process of its own (:func:`_mapping_process`). Each COLMAP
    step runs on one thread, so the model depends on the seed alone. dev_light's five mappings
    took 145 s one after the other, 62 s two at once (in threads).
    """
    import pycolmap

    count, height, width = frames.shape[:3]
    size = feature_frame_size(height, width, config)
    scale = size[0] / width  # the focal's and the errors' factor, after rounding
    level = pycolmap.logging.minloglevel
    pycolmap.logging.minloglevel = COLMAP_LOG_LEVEL
    try:
        with tempfile.TemporaryDirectory(prefix="wildsmoke-colmap-") as folder:
            root = Path(folder)
            names = _write_inputs(root, frames, smoke, config, size)
            database = _features_and_matches(pycolmap, root, names, config)
            seeds = [config.seed + r for r in range(config.colmap_runs)]
            with ThreadPoolExecutor(max_workers=max(1, threads)) as pool:
                written = list(pool.map(lambda seed: _mapping_process(database, seed, count), seeds))
            runs = [pycolmap.Reconstruction(path) for path in written if path is not None]
            model = _consensus(runs, count)
    finally:
        pycolmap.logging.minloglevel = level
    if model is None:
        return None
    registered = np.zeros(count, bool)
    c2w = np.tile(np.eye(4), (count, 1, 1))
    for image in model.images.values():
        if not image.has_pose:
            continue
        i = names.index(image.name)
        w2c = image.cam_from_world().matrix()
        c2w[i, :3, :3] = w2c[:3, :3].T
        c2w[i, :3, 3] = -w2c[:3, :3].T @ w2c[:3, 3]
        registered[i] = True
    xyz = np.array([p.xyz for p in model.points3D.values()]).reshape(-1, 3)
    centre = c2w[registered, :3, 3].mean(axis=0)
    depth = float(np.median(np.linalg.norm(xyz - centre, axis=1))) if len(xyz) else 0.0
    error = float(model.compute_mean_reprojection_error()) / scale
    focals = tuple(_focal_px(m) / scale for m in runs)
    return Reconstruction(registered, c2w, _focal_px(model) / scale, len(xyz), depth, error, focals)


if __name__ == "__main__":  # one mapping (_mapping_process): DATABASE SEED COUNT -> the model's folder on stdout
    found = _largest_model(Path(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]))
    print(found if found is not None else "")
