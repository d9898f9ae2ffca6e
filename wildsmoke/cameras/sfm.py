"""The builtin backend: structure from motion on the background of the clip (no download).

SIFT outside the smoke masks, mutual ratio-test matches verified by a fundamental matrix,
tracks, a focal search over short reconstructions, incremental registration by PnP and
:mod:`wildsmoke.cameras.bundle_adjustment`; then the smoke points from the masks
(:mod:`wildsmoke.cameras.points`). Pure numpy / OpenCV.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from wildsmoke.cameras.bundle_adjustment import Reconstruction, bundle_adjust
from wildsmoke.cameras.model import CameraConfig, Cameras
from wildsmoke.cameras.points import points_from_views, resize_masks
from wildsmoke.cameras.stereo import plane_sweep_depth
from wildsmoke.cameras.transforms import MIN_FOV
from wildsmoke.cameras.world import fill_points, normalise_world
from wildsmoke.core.geometry import (
    MIN_COUNT,
    MIN_DEPTH,
    MIN_FOCAL_PX,
    NORM_FLOOR,
    intrinsics,
    nearest_rotation,
    opencv_to_opengl,
    rodrigues,
    rotation_vector,
    scale_intrinsics,
    unit,
)
from wildsmoke.core.imaging import resize_stack, working_size

# Largest ratio between a homography's singular values under which K^-1 H K counts as a
# rotation (pure-rotation fallback); also guards the division by the smallest one.
SINGULAR_FLOOR = 1e-12


# ---------------------------------------------------------------------------------------------
# Backend 3: builtin structure from motion on the background + smoke points from the masks
# ---------------------------------------------------------------------------------------------
def _gray_u8(frame: np.ndarray) -> np.ndarray:
    """(H,W,3) or (H,W) float in [0,1] -> (H,W) uint8 luma."""
    f = np.asarray(frame, np.float32)
    g = f @ np.array([0.299, 0.587, 0.114], np.float32) if f.ndim == 3 else f
    return np.clip(g * 255.0 + 0.5, 0, 255).astype(np.uint8)


def _detect(frame: np.ndarray, smoke: np.ndarray, config: CameraConfig, sift) -> tuple[np.ndarray, np.ndarray]:
    """SIFT on the background of one frame: (keypoints (n,2) px, OpenCV convention (pixel
    centres at integers) of the working size, descriptors (n,128) float32)."""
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
    gray = _gray_u8(frame)
    scale = max(1.0, config.feature_size / side)
    if scale > 1.0:
        size = (int(round(width * scale)), int(round(height * scale)))
        gray = cv2.resize(gray, size, interpolation=cv2.INTER_CUBIC)
        bg = cv2.resize(bg, size, interpolation=cv2.INTER_NEAREST)
    kp, des = sift.detectAndCompute(gray, bg * 255)
    if des is None or len(kp) == 0:
        return np.zeros((0, 2)), np.zeros((0, 128), np.float32)
    sx, sy = gray.shape[1] / width, gray.shape[0] / height
    pts = np.array([k.pt for k in kp], np.float64)
    pts = np.stack([(pts[:, 0] + 0.5) / sx - 0.5, (pts[:, 1] + 0.5) / sy - 0.5], axis=1)
    return pts, des.astype(np.float32)


def _mutual_matches(d1: np.ndarray, d2: np.ndarray, ratio: float) -> np.ndarray:
    """Mutual nearest neighbours passing Lowe's ratio test both ways: (m,2) index pairs."""
    if len(d1) < 2 or len(d2) < 2:
        return np.zeros((0, 2), np.int64)
    bf = cv2.BFMatcher(cv2.NORM_L2)

    def one_way(a, b):
        best = np.full(len(a), -1, np.int64)
        for m in bf.knnMatch(a, b, k=2):
            if len(m) == 2 and m[0].distance < ratio * m[1].distance:
                best[m[0].queryIdx] = m[0].trainIdx
        return best

    f12, f21 = one_way(d1, d2), one_way(d2, d1)
    q = np.nonzero(f12 >= 0)[0]
    q = q[f21[f12[q]] == q]
    return np.stack([q, f12[q]], axis=1)


def _verify_pair(p1: np.ndarray, p2: np.ndarray, config: CameraConfig) -> tuple[np.ndarray | None, float]:
    """Fundamental-matrix RANSAC on matched points (m,2)+(m,2): (inlier mask or None, parallax
    px = 75th percentile of the residuals of the best homography over those inliers)."""
    if len(p1) < max(8, config.min_matches):
        return None, 0.0
    try:
        _, inl = cv2.findFundamentalMat(p1, p2, cv2.USAC_MAGSAC, config.ransac_px, 0.999, 5000)
    except cv2.error:
        return None, 0.0
    if inl is None or int(inl.sum()) < config.min_matches:
        return None, 0.0
    inl = inl.ravel().astype(bool)
    a, b = p1[inl], p2[inl]
    try:
        hmat, _ = cv2.findHomography(a, b, cv2.RANSAC, config.ransac_px)
    except cv2.error:
        hmat = None
    if hmat is None:
        return inl, float("inf")
    proj = np.c_[a, np.ones(len(a))] @ hmat.T
    w = np.where(np.abs(proj[:, 2]) > NORM_FLOOR, proj[:, 2], NORM_FLOOR)
    res = np.linalg.norm(proj[:, :2] / w[:, None] - b, axis=1)
    return inl, float(np.percentile(res, 75))


def _tracks(feats: list, pairs: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Tracks from verified pairwise matches (connected components; a track seen twice in one
    frame is dropped). Returns observations (cam (M,), track (M,), uv (M,2)) and the number of
    tracks."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    sizes = np.array([len(f[0]) for f in feats])
    offs = np.concatenate([[0], np.cumsum(sizes)])
    total = int(offs[-1])
    rows, cols = [], []
    for (a, b), (m, *_) in pairs.items():
        rows.append(offs[a] + m[:, 0])
        cols.append(offs[b] + m[:, 1])
    if not rows or total == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 2)), 0
    r, c = np.concatenate(rows), np.concatenate(cols)
    graph = coo_matrix((np.ones(len(r)), (r, c)), shape=(total, total))
    _, label = connected_components(graph, directed=False)
    cam = np.repeat(np.arange(len(feats)), sizes)
    size = np.bincount(label)
    key = label * len(feats) + cam
    dup = np.bincount(key, minlength=int(key.max()) + 1)[key] > 1
    bad = np.zeros(len(size), bool)
    bad[label[dup]] = True
    keep = (size[label] >= 2) & ~bad[label]
    uv = np.concatenate([f[0] for f in feats])
    _, track = np.unique(label[keep], return_inverse=True)
    return cam[keep], track.ravel(), uv[keep], int(track.max()) + 1 if keep.any() else 0


def _triangulate(rec: Reconstruction, cam: np.ndarray, trk: np.ndarray, uv: np.ndarray, config: CameraConfig) -> None:
    """Triangulate (DLT, two views: the first and last registered observation) every track that
    has two registered views and no point yet; keep points in front of both views, with
    reprojection error < 2 pnp_px and a ray angle above 1 deg."""
    ok = rec.reg[cam] & ~rec.hasX[trk]
    if not ok.any():
        return
    c, tr, p = cam[ok], trk[ok], uv[ok]
    order = np.lexsort((c, tr))
    c, tr, p = c[order], tr[order], p[order]
    first = np.r_[True, tr[1:] != tr[:-1]]
    last = np.r_[tr[1:] != tr[:-1], True]
    i0, i1 = np.nonzero(first)[0], np.nonzero(last)[0]
    multi = i1 > i0
    i0, i1 = i0[multi], i1[multi]
    if len(i0) == 0:
        return
    k = rec.k
    pa = np.einsum("ij,njk->nik", k, np.concatenate([rec.R[c[i0]], rec.t[c[i0], :, None]], 2))
    pb = np.einsum("ij,njk->nik", k, np.concatenate([rec.R[c[i1]], rec.t[c[i1], :, None]], 2))
    ua, ub = p[i0], p[i1]
    a = np.stack(
        [
            ua[:, 0, None] * pa[:, 2] - pa[:, 0],
            ua[:, 1, None] * pa[:, 2] - pa[:, 1],
            ub[:, 0, None] * pb[:, 2] - pb[:, 0],
            ub[:, 1, None] * pb[:, 2] - pb[:, 1],
        ],
        1,
    )
    _, _, vt = np.linalg.svd(a)
    h = vt[:, -1]
    w = np.where(np.abs(h[:, 3]) > NORM_FLOOR, h[:, 3], NORM_FLOOR)
    x = h[:, :3] / w[:, None]
    # checks: depth, reprojection, ray angle
    good = np.abs(h[:, 3]) > NORM_FLOOR
    for pm, uu in ((pa, ua), (pb, ub)):
        xh = np.einsum("nij,nj->ni", pm, np.c_[x, np.ones(len(x))])
        z = xh[:, 2]
        good &= z > MIN_DEPTH
        zs = np.where(z > MIN_DEPTH, z, 1.0)
        good &= np.linalg.norm(xh[:, :2] / zs[:, None] - uu, axis=1) < 2.0 * config.pnp_px
    ca = -np.einsum("nji,nj->ni", rec.R[c[i0]], rec.t[c[i0]])
    cb = -np.einsum("nji,nj->ni", rec.R[c[i1]], rec.t[c[i1]])
    ra, rb = unit(x - ca), unit(x - cb)
    good &= np.einsum("ni,ni->n", ra, rb) < math.cos(math.radians(1.0))
    rec.X[tr[i0[good]]] = x[good]
    rec.hasX[tr[i0[good]]] = True


def _register(rec: Reconstruction, ci: int, cam, trk, uv, config: CameraConfig) -> bool:
    """Register keyframe ``ci`` by PnP RANSAC (SQPnP) + LM refinement on the triangulated tracks."""
    sel = (cam == ci) & rec.hasX[trk]
    if sel.sum() < config.min_pnp_points:
        return False
    obj, img = rec.X[trk[sel]], uv[sel]
    try:
        ok, rvec, tvec, inl = cv2.solvePnPRansac(
            obj,
            img,
            rec.k,
            None,
            iterationsCount=300,
            reprojectionError=config.pnp_px,
            confidence=0.999,
            flags=cv2.SOLVEPNP_SQPNP,
        )
    except cv2.error:
        return False
    if not ok or inl is None or len(inl) < config.min_pnp_points:
        return False
    inl = inl.ravel()
    rvec, tvec = cv2.solvePnPRefineLM(obj[inl], img[inl], rec.k, None, rvec, tvec)
    if not (np.all(np.isfinite(rvec)) and np.all(np.isfinite(tvec))):
        return False
    rec.R[ci] = cv2.Rodrigues(rvec)[0]
    rec.t[ci] = tvec.ravel()
    rec.reg[ci] = True
    return True


def _reconstruct(
    f: float,
    n_kf: int,
    n_tracks: int,
    cam,
    trk,
    uv,
    pairs: dict,
    inits: list,
    size: tuple[int, int],
    config: CameraConfig,
    nfev: int,
) -> Reconstruction | None:
    """Incremental SfM at focal f (px): essential matrix on the first pair of ``inits`` whose
    essential-matrix inliers keep 90% of its verified matches (else the best ratio), then PnP
    registration of the keyframe with most 2D-3D matches, triangulation, periodic bundle
    adjustment at fixed focal. None when no initial pair gives a pose."""
    width, height = size
    rec = Reconstruction(n_kf, n_tracks, f, width / 2.0 - 0.5, height / 2.0 - 0.5)
    best = None
    for a, b in inits:
        pa, pb = pairs[(a, b)][2], pairs[(a, b)][3]
        try:
            e, emask = cv2.findEssentialMat(pa, pb, rec.k, cv2.RANSAC, 0.9999, config.ransac_px, 5000)
        except cv2.error:
            continue
        if e is None or e.shape != (3, 3):
            continue
        n_ok, r, t, _ = cv2.recoverPose(e, pa, pb, rec.k, mask=emask)
        ratio = n_ok / max(len(pa), MIN_COUNT)
        if n_ok >= config.min_matches and (best is None or ratio > best[0]):
            best = (ratio, a, b, r, t)
        if ratio >= 0.9:
            break
    if best is None:
        return None
    _, a, b, r, t = best
    rec.fixed = a
    rec.reg[a] = rec.reg[b] = True
    rec.R[b], rec.t[b] = r, t.ravel()
    _triangulate(rec, cam, trk, uv, config)
    last_ba = 2
    failed: set[int] = set()
    while True:
        cand = [i for i in range(n_kf) if not rec.reg[i] and i not in failed]
        if not cand:
            break
        counts = [int(((cam == i) & rec.hasX[trk]).sum()) for i in cand]
        best = cand[int(np.argmax(counts))]
        if max(counts) < config.min_pnp_points:
            break
        if _register(rec, best, cam, trk, uv, config):
            _triangulate(rec, cam, trk, uv, config)
            if rec.reg.sum() >= last_ba + max(4, last_ba // 2):
                bundle_adjust(rec, cam, trk, uv, config, max(3, nfev // 3), False)
                last_ba = int(rec.reg.sum())
        else:
            failed.add(best)
    bundle_adjust(rec, cam, trk, uv, config, nfev, False)
    return rec


def _interpolate_poses(known: np.ndarray, c2w_known: np.ndarray, t_all: int) -> np.ndarray:
    """Poses (t_all,4,4) at every frame from poses at sorted frame indices ``known``: rotations
    by slerp, centres linearly; constant beyond the ends."""
    out = np.tile(np.eye(4), (t_all, 1, 1))
    for t in range(t_all):
        j = int(np.searchsorted(known, t))
        if j < len(known) and known[j] == t:
            out[t] = c2w_known[j]
            continue
        if j == 0 or j == len(known):
            out[t] = c2w_known[0 if j == 0 else -1]
            continue
        a, b = j - 1, j
        s = (t - known[a]) / max(known[b] - known[a], MIN_COUNT)
        ra, rb = c2w_known[a, :3, :3], c2w_known[b, :3, :3]
        rel = rotation_vector(ra.T @ rb)
        out[t, :3, :3] = ra @ rodrigues((s * rel)[None])[0]
        out[t, :3, 3] = (1 - s) * c2w_known[a, :3, 3] + s * c2w_known[b, :3, 3]
    return out


def _rotation_only(
    feats: list, kf: np.ndarray, size: tuple[int, int], config: CameraConfig, notes: list[str]
) -> tuple[np.ndarray, float]:
    """Pure-rotation fallback: OpenCV camera-to-world rotations (n_kf,3,3) chained from the
    homographies of consecutive keyframes, and the focal (px) for which ``K^-1 H K`` is
    closest to a rotation (``fallback_focal`` when the camera does not turn)."""
    width, height = size
    side = max(width, height)
    homs = []
    for i in range(len(kf) - 1):
        m = _mutual_matches(feats[i][1], feats[i + 1][1], config.ratio_test)
        hm = None
        if len(m) >= config.min_matches:
            try:
                hm, _ = cv2.findHomography(feats[i][0][m[:, 0]], feats[i + 1][0][m[:, 1]], cv2.RANSAC, config.ransac_px)
            except cv2.error:
                hm = None
        homs.append(hm)
    good = [h for h in homs if h is not None]
    if len(good) < len(homs):
        notes.append(f"rotation-only: {len(homs) - len(good)} keyframe steps without a homography (held still)")
    corners = np.array([[0, 0, 1], [width, 0, 1], [0, height, 1], [width, height, 1.0]])
    moved = 0.0
    for h in good:
        p = corners @ h.T
        moved = max(moved, float(np.abs(p[:, :2] / np.maximum(np.abs(p[:, 2:]), NORM_FLOOR) - corners[:, :2]).max()))
    f = config.fallback_focal * side
    if moved > 2.0 and good:
        grid = np.geomspace(config.focal_min, config.focal_max, 60) * side
        cost = []
        for fc in grid:
            k = intrinsics(max(fc, MIN_FOCAL_PX), max(fc, MIN_FOCAL_PX), width / 2 - 0.5, height / 2 - 0.5)
            kinv = np.linalg.inv(k)  # f >= MIN_FOCAL_PX: invertible
            c = 0.0
            for h in good:
                s = np.linalg.svd(kinv @ h @ k, compute_uv=False)
                c += math.log(max(s[0], SINGULAR_FLOOR) / max(s[2], SINGULAR_FLOOR))
            cost.append(c)
        f = float(grid[int(np.argmin(cost))])
        notes.append(f"rotation-only: focal {f:.1f} px from the homographies")
    else:
        notes.append(f"rotation-only: the camera barely turns; focal set to fallback_focal ({f:.1f} px)")
    f = max(f, MIN_FOCAL_PX)  # K is invertible for f > 0
    k = intrinsics(f, f, width / 2 - 0.5, height / 2 - 0.5)
    kinv = np.linalg.inv(k)
    w2c = [np.eye(3)]
    for h in homs:
        if h is None:
            w2c.append(w2c[-1])
            continue
        m = kinv @ h @ k
        det = np.linalg.det(m)
        m = m / np.cbrt(det) if abs(det) > SINGULAR_FLOOR else m
        w2c.append(nearest_rotation(m) @ w2c[-1])
    return np.stack([r.T for r in w2c]), f


def _subset(cam, trk, uv, pairs: dict, keep: np.ndarray):
    """Observations and pairs restricted to keyframes ``keep`` (sorted indices), renumbered."""
    remap = np.full(int(cam.max()) + 1 if len(cam) else 1, -1)
    remap[keep] = np.arange(len(keep))
    sel = remap[cam] >= 0
    c, t, u = remap[cam[sel]], trk[sel], uv[sel]
    cnt = np.bincount(t, minlength=int(trk.max()) + 1 if len(trk) else 1)
    ok = cnt[t] >= 2
    c, t, u = c[ok], t[ok], u[ok]
    _, t = np.unique(t, return_inverse=True)
    sp = {(int(remap[a]), int(remap[b])): v for (a, b), v in pairs.items() if remap[a] >= 0 and remap[b] >= 0}
    return c, t.ravel(), u, int(t.max()) + 1 if len(t) else 0, sp


def _init_pairs(pairs: dict, config: CameraConfig, n: int = 8) -> list:
    """Up to n verified pairs with parallax, best first by inliers x parallax (capped at 10 px)."""
    inf = {p: v for p, v in pairs.items() if v[1] >= config.min_parallax_px}
    return sorted(inf, key=lambda p: -len(inf[p][0]) * min(inf[p][1], 10.0))[:n]


def _solve_focal_and_poses(
    cam, trk, uv, pairs: dict, n_kf: int, n_tracks: int, size: tuple[int, int], config: CameraConfig, notes: list[str]
) -> Reconstruction | None:
    """Focal search, then the full reconstruction and its refinement (see :func:`builtin`)."""
    width, height = size
    side = max(width, height)
    f_prior = config.focal_prior * side
    step = max(1, int(math.ceil(n_kf / max(config.search_keyframes, 3))))
    sub = np.arange(0, n_kf, step)
    sc, st, su, snt, sp = _subset(cam, trk, uv, pairs, sub)
    s_init = _init_pairs(sp, config)
    if not s_init:
        sub, sc, st, su, snt, sp = np.arange(n_kf), cam, trk, uv, n_tracks, pairs
        s_init = _init_pairs(sp, config)
    cands = sorted(set(np.geomspace(config.focal_min, config.focal_max, config.focal_steps) * side) | {f_prior})
    tried = []
    for f in cands:
        r = _reconstruct(float(f), len(sub), snt, sc, st, su, sp, s_init, size, config, config.search_iterations)
        if r is None or r.reg.sum() < 2:
            continue
        use = r.reg[sc] & r.hasX[st]
        med = float(np.median(r.residuals(sc[use], st[use], su[use]))) if use.any() else math.inf
        tried.append((int(r.reg.sum()), med, float(f)))
    if not tried:
        return None
    most = max(t[0] for t in tried)
    ok = [t for t in tried if t[0] >= 0.9 * most and math.isfinite(t[1])]
    if not ok:
        return None
    best = min(ok, key=lambda t: t[1])
    at_prior = [t for t in ok if t[2] == f_prior]
    f0 = best[2]
    if at_prior and at_prior[0][1] <= (1.0 + config.focal_tolerance) * best[1]:
        f0 = f_prior
    notes.append(
        "focal search (median px error at " + ", ".join(f"{t[2]:.0f}:{t[1]:.3f}" for t in tried) + f"): start at {f0:.1f} px"
    )
    init = _init_pairs(pairs, config)
    rec = _reconstruct(f0, n_kf, n_tracks, cam, trk, uv, pairs, init, size, config, config.search_iterations)
    if rec is None or rec.reg.sum() < 2:
        return None
    free = config.focal_prior_sigma > 0
    for rnd in range(2):
        use = rec.reg[cam] & rec.hasX[trk]
        err = rec.residuals(cam, trk, uv)
        if rnd == 1:  # one outlier rejection, then re-adjust
            keep = ~(use & ~(err < 4.0 * config.huber_px))
            cam, trk, uv = cam[keep], trk[keep], uv[keep]
            nobs = np.bincount(trk[rec.reg[cam]], minlength=n_tracks)
            rec.hasX &= nobs >= 2
            use = rec.reg[cam] & rec.hasX[trk]
            err = rec.residuals(cam, trk, uv)
        sig2 = float(np.mean(np.minimum(err[use], config.huber_px) ** 2)) if use.any() else 1.0
        weight = use.sum() * sig2 / max(config.focal_prior_sigma, MIN_FOV) ** 2
        bundle_adjust(
            rec, cam, trk, uv, config, config.ba_iterations if rnd == 0 else max(1, config.ba_iterations // 2), free, (f0, weight)
        )
    return rec


def builtin(frames: np.ndarray, masks: np.ndarray, config: CameraConfig = CameraConfig()) -> Cameras:
    """Cameras from the background alone, then smoke points from the masks.

    frames (T,H,W,3) float RGB in [0,1]; masks (T,H',W') soft in [0,1] (resized to H,W).
    1. Keyframes (at most ``max_keyframes``, evenly spaced); SIFT on the background (outside
       the dilated smoke masks, frames upscaled to ``feature_size``); mutual ratio-test
       matches with the next ``match_window`` keyframes, verified by a fundamental matrix.
    2. Pairs whose matches a homography explains (parallax < ``min_parallax_px``) carry no
       baseline; when none has a baseline the motion is a pure rotation (or none): fallback
       with rotations from homographies, every centre at one point, the points from the
       single-view silhouette at unit depth (``strict`` raises ValueError instead).
    3. Focal: incremental SfM (essential matrix on a pair whose E keeps 90% of its matches,
       PnP, triangulation, periodic fixed-focal bundle adjustment) on ``search_keyframes``
       keyframes for ``focal_steps`` log-spaced focals and the prior ``focal_prior``; the
       prior is kept unless a focal registering as many keyframes has a median error lower by
       more than ``focal_tolerance``. Then the full reconstruction at that focal and a bundle
       adjustment (Levenberg-Marquardt + Schur, Huber) over focal + poses + points with a
       log-normal focal prior (``focal_prior_sigma``, weighted like the whole data term at one
       sigma), one outlier rejection, a second adjustment. Orbits fixating the smoke are
       nearly critical for self-calibration: there the focal stays close to the prior (on the
       synthetic scenes the data alone drifts to +9%).
    4. Non-keyframes (and keyframes that failed to register) are interpolated (slerp).
    5. Points: the smoke of the first frame with a mask, its axis depth triangulated per row
       from the masks of up to ``axis_views`` frames, filled as a body of revolution, checked
       against the other masks, voxel downsampled (:func:`points_from_views`); then the
       normalised world (module docstring).
    6. Depth: plane-sweep stereo of the background (:func:`background_depth`, at ``stereo_size``
       px), NaN under the smoke and where not confident; none after the fallback.
    """
    frames = np.asarray(frames)
    if frames.ndim != 4 or frames.shape[-1] != 3:
        raise ValueError(f"frames must be (T,H,W,3), got {frames.shape}")
    t_n, height, width = frames.shape[:3]
    masks = np.asarray(masks)
    if masks.ndim != 3 or len(masks) != t_n:
        raise ValueError(f"masks has shape {masks.shape}: expected (T,H,W) with T = {t_n} frames")
    if t_n < 2:
        raise ValueError("builtin needs at least two frames")
    notes: list[str] = []
    smoke = resize_masks(masks, height, width) > config.mask_threshold
    n_kf = min(t_n, max(3, config.max_keyframes))
    kf = np.unique(np.round(np.linspace(0, t_n - 1, n_kf)).astype(int))
    n_kf = len(kf)
    sift = cv2.SIFT_create(nfeatures=config.sift_features, contrastThreshold=config.sift_contrast)
    feats = [_detect(frames[t], smoke[t], config, sift) for t in kf]
    pairs: dict = {}
    for a in range(n_kf):
        for b in range(a + 1, min(n_kf, a + 1 + config.match_window)):
            m = _mutual_matches(feats[a][1], feats[b][1], config.ratio_test)
            if len(m) < config.min_matches:
                continue
            p1, p2 = feats[a][0][m[:, 0]], feats[b][0][m[:, 1]]
            inl, parallax = _verify_pair(p1, p2, config)
            if inl is None:
                continue
            pairs[(a, b)] = (m[inl], parallax, p1[inl], p2[inl])
    cam, trk, uv, n_tracks = _tracks(feats, pairs)
    if n_tracks > config.max_tracks:
        length = np.bincount(trk)
        keep_t = np.argsort(-length, kind="stable")[: config.max_tracks]
        sel = np.isin(trk, keep_t)
        remap = np.full(n_tracks, -1)
        remap[np.sort(keep_t)] = np.arange(len(keep_t))
        cam, trk, uv, n_tracks = cam[sel], remap[trk[sel]], uv[sel], len(keep_t)
    informative = {p: v for p, v in pairs.items() if v[1] >= config.min_parallax_px}
    notes.append(f"{n_kf} keyframes, {len(pairs)} verified pairs ({len(informative)} with parallax), {n_tracks} tracks")

    rec = None
    side = max(width, height)
    if informative:
        rec = _solve_focal_and_poses(cam, trk, uv, pairs, n_kf, n_tracks, (width, height), config, notes)
    if rec is not None:
        use = rec.reg[cam] & rec.hasX[trk]
        err = rec.residuals(cam[use], trk[use], uv[use])
        notes.append(
            f"bundle adjustment: focal {rec.f:.1f} px ({rec.f / side:.3f} x max(W,H)), "
            f"{int(rec.reg.sum())}/{n_kf} keyframes, {int(rec.hasX.sum())} points, "
            f"median error {float(np.median(err)):.2f} px"
        )
        finite = np.all(np.isfinite(rec.R)) and np.all(np.isfinite(rec.t)) and math.isfinite(rec.f)
        centres = -np.einsum("nji,nj->ni", rec.R[rec.reg], rec.t[rec.reg])
        depth = np.median(np.linalg.norm(rec.X[rec.hasX] - centres.mean(0), axis=1)) if rec.hasX.any() else 0.0
        spread = float(np.linalg.norm(centres - centres.mean(0), axis=1).max())
        f_ok = 0.5 * config.focal_min * side < rec.f < 2.0 * config.focal_max * side
        if not finite or spread < 1e-3 * max(depth, MIN_DEPTH) or not f_ok:
            notes.append("reconstruction degenerate (no baseline or focal out of range)")
            rec = None
    degenerate = rec is None
    if degenerate:
        if config.strict:
            raise ValueError(
                "builtin: degenerate camera motion (pure rotation, static camera or too few "
                "background matches); no baseline to triangulate the smoke"
            )
        notes.append("no baseline (pure rotation, static camera or too few matches): rotation-only fallback")
        r_c2w, f = _rotation_only(feats, kf, (width, height), config, notes)
        c2w_cv = np.tile(np.eye(4), (n_kf, 1, 1))
        c2w_cv[:, :3, :3] = r_c2w
        known = kf
    else:
        f = rec.f
        reg = np.nonzero(rec.reg)[0]
        c2w_cv = np.tile(np.eye(4), (len(reg), 1, 1))
        c2w_cv[:, :3, :3] = np.swapaxes(rec.R[reg], 1, 2)
        c2w_cv[:, :3, 3] = -np.einsum("nji,nj->ni", rec.R[reg], rec.t[reg])
        known = kf[reg]
        if len(reg) < n_kf:
            notes.append(f"{n_kf - len(reg)} keyframes not registered: interpolated")
    c2w_cv = _interpolate_poses(known, c2w_cv, t_n)
    if len(known) < t_n:
        notes.append(f"{t_n - len(known)} frames interpolated between keyframes")
    c2w = opencv_to_opengl(c2w_cv)
    k = np.tile(intrinsics(f, f, width / 2.0, height / 2.0), (t_n, 1, 1))
    pcfg = config
    if degenerate:
        pcfg = _replace(config, single_view_depth=config.single_view_depth or 1.0)
    found, n2 = points_from_views(c2w, k, smoke, pcfg, world_origin_hint=False)
    notes += n2
    points = fill_points(found, config, notes, "builtin")
    c2w, points, sim, n3 = normalise_world(c2w, points, config.level_world)
    depth = None
    if config.stereo_size > 0 and not degenerate:
        depth = background_depth(frames, masks, c2w, k, config.stereo_size)
        n3.append(f"plane-sweep depth of the background at {100.0 * float(np.isfinite(depth).mean()):.1f}% of the pixels")
    elif config.stereo_size > 0:
        n3.append("no baseline: no plane-sweep depth")
    return Cameras(c2w, k, points, width, height, "builtin", notes + n3, sim, depth=depth)


def background_depth(frames: np.ndarray, masks: np.ndarray, c2w: np.ndarray, k: np.ndarray, side: int) -> np.ndarray:
    """(T,H,W) float32 plane-sweep depth (:func:`wildsmoke.cameras.stereo.plane_sweep_depth`, NaN
    where not confident) of frames (T,H,W,3) in [0,1] with soft masks (T,H',W'), OpenGL c2w
    (T,4,4) and K (T,3,3) px, swept at ``side`` px on the long side (never upscaled) and
    upsampled to (H,W) by nearest neighbour, so no NaN blends into a depth."""
    t_n, height, width = frames.shape[:3]
    size = working_size(height, width, side)
    small_k = scale_intrinsics(np.asarray(k, np.float64), (height, width), size)
    small_masks = resize_stack(resize_masks(masks, height, width), size)
    depth, _ = plane_sweep_depth(resize_stack(frames, size), c2w, small_k, small_masks)
    return resize_stack(depth, (height, width), nearest=True).astype(np.float32)


def _replace(config: CameraConfig, **kw) -> CameraConfig:
    from dataclasses import replace

    return replace(config, **kw)
