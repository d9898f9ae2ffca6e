"""Feature tracks on the background of a clip for the builtin structure from motion. Pure OpenCV / numpy.

Corners (Shi-Tomasi) outside the dilated smoke masks, followed frame to frame by pyramidal
Lucas-Kanade with a forward-backward check, topped up where the image has no track; a track
ends when it is lost, enters the smoke or leaves the image. Every frame is tracked, so the
motion between two tracked frames stays small; observations are kept at the keyframes.
Consecutive frames give long tracks (a background point followed for as long as it is seen),
where descriptor matching between keyframes links fewer of them.
"""

from __future__ import annotations

import cv2
import numpy as np

from wildsmoke.cameras.model import CameraConfig

# Lucas-Kanade: pyramid levels and the stopping rule of each level's iterations.
LK_LEVELS = 3
LK_CRITERIA = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01)
# Shi-Tomasi quality level (of the strongest corner's) under which a corner is not seeded.
CORNER_QUALITY = 0.005
# New corners are seeded when fewer than this share of ``track_corners`` are alive.
TOP_UP_SHARE = 0.95


def gray_u8(frame: np.ndarray) -> np.ndarray:
    """(H,W,3) or (H,W) float in [0,1] -> (H,W) uint8 luma."""
    f = np.asarray(frame, np.float32)
    g = f @ np.array([0.299, 0.587, 0.114], np.float32) if f.ndim == 3 else f
    return np.clip(g * 255.0 + 0.5, 0, 255).astype(np.uint8)


def background_mask(smoke: np.ndarray, config: CameraConfig) -> np.ndarray:
    """(H,W) uint8, 1 where features may lie: outside the smoke dilated by ``mask_dilate`` and
    inside the ``border``. smoke (H,W) bool."""
    height, width = smoke.shape
    side = max(height, width)
    bg = np.ones((height, width), np.uint8)
    dil = int(round(config.mask_dilate * side))
    if smoke.any():
        grown = cv2.dilate(smoke.astype(np.uint8), np.ones((2 * dil + 1, 2 * dil + 1), np.uint8)) if dil > 0 else smoke
        bg[grown > 0] = 0
    b = int(round(config.border * side))
    if b > 0:
        bg[:b], bg[-b:], bg[:, :b], bg[:, -b:] = 0, 0, 0, 0
    return bg


def klt_tracks(
    frames: np.ndarray, smoke: np.ndarray, keyframes: np.ndarray, config: CameraConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Tracks over every frame, observed at the keyframes.

    frames (T,H,W,3) float in [0,1]; smoke (T,H,W) bool; keyframes (K,) sorted frame indices.
    Frames are upscaled to ``feature_size`` on the long side; ``track_corners`` tracks at a
    time, at least ``track_spacing`` px (working size) apart; a step is kept when Lucas-Kanade
    (window ``track_window`` px of the upscaled frame) brings the point back within
    ``track_fb_px`` px (working size). Returns observations (keyframe index (M,), track (M,),
    uv (M,2) px, OpenCV convention (pixel centres at integers) of the working size) and the
    number of tracks; each track has at least two keyframe observations.
    """
    t_n, height, width = smoke.shape
    side = max(height, width)
    scale = max(1.0, config.feature_size / side)
    size = (int(round(width * scale)), int(round(height * scale)))
    sx, sy = size[0] / width, size[1] / height
    lk = dict(winSize=(config.track_window, config.track_window), maxLevel=LK_LEVELS, criteria=LK_CRITERIA)
    spacing = max(1, int(round(config.track_spacing * scale)))
    key_of = np.full(t_n, -1)
    key_of[keyframes] = np.arange(len(keyframes))
    pts = np.zeros((0, 2), np.float32)
    ids = np.zeros(0, np.int64)
    next_id = 0
    cams, trks, uvs = [], [], []
    prev = None
    for t in range(t_n):
        gray = gray_u8(frames[t])
        if scale > 1.0:
            gray = cv2.resize(gray, size, interpolation=cv2.INTER_CUBIC)
        bg = cv2.resize(background_mask(smoke[t], config), size, interpolation=cv2.INTER_NEAREST)
        if prev is not None and len(pts):
            fwd, st, _ = cv2.calcOpticalFlowPyrLK(prev, gray, pts.reshape(-1, 1, 2), None, **lk)
            back, st_b, _ = cv2.calcOpticalFlowPyrLK(gray, prev, fwd, None, **lk)
            fwd = fwd.reshape(-1, 2)
            fb = np.linalg.norm(back.reshape(-1, 2) - pts, axis=1) / scale
            ok = (st.ravel() == 1) & (st_b.ravel() == 1) & (fb < config.track_fb_px)
            ok &= (fwd[:, 0] >= 0) & (fwd[:, 0] <= size[0] - 1) & (fwd[:, 1] >= 0) & (fwd[:, 1] <= size[1] - 1)
            xi = np.clip(np.round(fwd[:, 0]).astype(int), 0, size[0] - 1)
            yi = np.clip(np.round(fwd[:, 1]).astype(int), 0, size[1] - 1)
            ok &= bg[yi, xi] > 0
            pts, ids = fwd[ok], ids[ok]
        if len(pts) < TOP_UP_SHARE * config.track_corners:
            free = bg.copy()
            for p in pts:
                cv2.circle(free, (int(round(p[0])), int(round(p[1]))), spacing, 0, -1)
            new = cv2.goodFeaturesToTrack(gray, config.track_corners - len(pts), CORNER_QUALITY, spacing, mask=free * 255)
            if new is not None:
                new = new.reshape(-1, 2).astype(np.float32)
                pts = np.concatenate([pts, new])
                ids = np.concatenate([ids, np.arange(next_id, next_id + len(new))])
                next_id += len(new)
        if key_of[t] >= 0 and len(pts):
            cams.append(np.full(len(pts), key_of[t]))
            trks.append(ids.copy())
            uvs.append(np.stack([(pts[:, 0] + 0.5) / sx - 0.5, (pts[:, 1] + 0.5) / sy - 0.5], axis=1).astype(np.float64))
        prev = gray
    if not cams:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 2)), 0
    cam, trk, uv = np.concatenate(cams), np.concatenate(trks), np.concatenate(uvs)
    keep = np.bincount(trk)[trk] >= 2
    if not keep.any():
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 2)), 0
    _, trk = np.unique(trk[keep], return_inverse=True)
    return cam[keep], trk.ravel(), uv[keep], int(trk.max()) + 1
