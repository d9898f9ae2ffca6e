"""Shared fixtures: small synthetic clips made by the tests themselves."""

from pathlib import Path

import cv2
import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data"


def write_video(path: Path, frames: np.ndarray, fps: float = 24.0) -> Path:
    """Write (T,H,W,3) uint8 RGB frames as an mp4v video."""
    height, width = frames.shape[1:3]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (width, height))
    for frame in frames:
        writer.write(np.ascontiguousarray(frame[..., ::-1]))
    writer.release()
    return path


@pytest.fixture
def clip() -> np.ndarray:
    """(8, 32, 48, 3) uint8: a smooth gradient with a bright blob moving right."""
    t, y, x = np.meshgrid(np.arange(8), np.arange(32), np.arange(48), indexing="ij")
    base = np.stack([x / 47, y / 31, 0.5 + 0 * x], axis=-1) * 200
    blob = np.exp(-(((x - 10 - 3 * t) ** 2 + (y - 16) ** 2) / 20.0))[..., None] * 55
    return (base + blob).astype(np.uint8)
