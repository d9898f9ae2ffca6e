"""Bundle adjustment of the builtin structure from motion: robust (Huber) Levenberg-Marquardt.

Cameras as rotation vectors and centres, one shared focal (optionally free, with a log prior),
tracks as 3D points; sparse normal equations solved by the Schur complement on the cameras.
"""

from __future__ import annotations

import math

import numpy as np

from wildsmoke.cameras.model import CameraConfig
from wildsmoke.core.geometry import MIN_COUNT, MIN_DEPTH, MIN_FOCAL_PX, NORM_FLOOR, intrinsics, rodrigues

# Levenberg-Marquardt: damping added to the diagonal on top of lambda x diag, so that blocks
# of unseen parameters (a point behind every camera, the scale gauge) stay invertible.
LM_DAMPING_FLOOR = 1e-9


def _skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrices (n,3,3) of vectors (n,3)."""
    s = np.zeros((len(v), 3, 3))
    s[:, 0, 1], s[:, 0, 2], s[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    s[:, 1, 0], s[:, 2, 0], s[:, 2, 1] = v[:, 2], -v[:, 1], v[:, 0]
    return s


def bundle_adjust(
    rec: Reconstruction,
    cam,
    trk,
    uv,
    config: CameraConfig,
    iterations: int,
    free_focal: bool,
    prior: tuple[float, float] | None = None,
) -> float:
    """Sparse bundle adjustment: Levenberg-Marquardt with the Schur complement on the points,
    analytic Jacobians, Huber loss (scale ``huber_px``) by reweighting. Optimises the
    registered cameras but the fixed one (rotation as a left increment, translation), the
    triangulated points and, when ``free_focal``, the shared focal, optionally under a prior
    ``(f0 px, weight px^2)`` adding ``weight/2 (ln f/f0)^2``. Updates ``rec``; returns the final
    robust cost per observation (inf when there is nothing to adjust)."""
    use = rec.reg[cam] & rec.hasX[trk]
    if use.sum() < 10:
        return float("inf")
    c, tr, p = cam[use], trk[use], uv[use]
    cams = np.nonzero(rec.reg)[0]
    cams = cams[cams != rec.fixed]
    nc = len(cams)
    cam_col = np.full(len(rec.reg), -1)
    cam_col[cams] = np.arange(nc)
    pts, pi = np.unique(tr, return_inverse=True)
    pi = pi.ravel()
    npt = len(pts)
    ci = cam_col[c]
    moving = ci >= 0
    nf = 1 if free_focal else 0
    ncp = 6 * nc + nf
    m = len(c)
    delta = config.huber_px

    def evaluate(rr, tt, xx, f):
        rx = np.einsum("mij,mj->mi", rr[c], xx[tr])
        xc = rx + tt[c]
        z = xc[:, 2]
        front = z > MIN_DEPTH
        zs = np.where(front, z, 1.0)
        q = xc[:, :2] / zs[:, None]
        res = f * q + np.array([rec.cx, rec.cy]) - p
        n = np.linalg.norm(res, axis=1)
        cost = np.where(n <= delta, 0.5 * n**2, delta * (n - 0.5 * delta))
        cost = np.where(front, cost, 0.5 * delta * delta * 100.0)
        total = float(cost.sum())
        if free_focal and prior is not None:
            total += 0.5 * prior[1] * math.log(max(f, MIN_FOCAL_PX) / max(prior[0], MIN_FOCAL_PX)) ** 2
        return total, res, n, front, rx, xc, zs, q

    rr, tt, xx, f = rec.R.copy(), rec.t.copy(), rec.X.copy(), rec.f
    cost, res, n, front, rx, xc, zs, q = evaluate(rr, tt, xx, f)
    lam = 1e-3
    for _ in range(max(1, iterations)):
        w = np.where(n <= delta, 1.0, delta / np.maximum(n, NORM_FLOOR)) * front
        a = np.zeros((m, 2, 3))
        inv_z = 1.0 / zs
        a[:, 0, 0] = f * inv_z
        a[:, 1, 1] = f * inv_z
        a[:, 0, 2] = -f * q[:, 0] * inv_z
        a[:, 1, 2] = -f * q[:, 1] * inv_z
        j_rot = -np.matmul(a, _skew(rx))
        j_c = np.concatenate([j_rot, a], axis=2) * moving[:, None, None]  # (m,2,6)
        j_x = np.matmul(a, rr[c])  # (m,2,3)
        j_f = q  # (m,2)
        wr = w[:, None] * res
        jcw = j_c * w[:, None, None]
        u_blk = _scatter_sum(ci[moving], np.matmul(jcw[moving].transpose(0, 2, 1), j_c[moving]).reshape(-1, 36), nc)
        g_c = _scatter_sum(ci[moving], np.einsum("mki,mk->mi", j_c[moving], wr[moving]), nc)
        v_blk = _scatter_sum(pi, np.matmul((j_x * w[:, None, None]).transpose(0, 2, 1), j_x).reshape(-1, 9), npt)
        v_blk = v_blk.reshape(-1, 3, 3)
        g_p = _scatter_sum(pi, np.einsum("mki,mk->mi", j_x, wr), npt)
        w_obs = np.matmul(jcw.transpose(0, 2, 1), j_x)  # (m,6,3), zero for the fixed camera
        u = np.zeros((ncp, ncp))
        for k6 in range(nc):
            u[6 * k6 : 6 * k6 + 6, 6 * k6 : 6 * k6 + 6] = u_blk[k6].reshape(6, 6)
        g = np.zeros(ncp)
        g[: 6 * nc] = g_c.ravel()
        # dense camera x point coupling (ncp, npt, 3): a track has one observation per camera
        wd = np.zeros((ncp, npt, 3))
        wd[(6 * ci[moving])[:, None] + np.arange(6)[None], pi[moving][:, None], :] = w_obs[moving]
        if free_focal:
            jfc = np.einsum("mk,mkj->mj", j_f * w[:, None], j_c)
            u[-1, : 6 * nc] = u[: 6 * nc, -1] = _scatter_sum(ci[moving], jfc[moving], nc).ravel()
            u[-1, -1] = float((w[:, None] * j_f * j_f).sum())
            g[-1] = float((j_f * wr).sum())
            if prior is not None:
                fs = max(f, MIN_FOCAL_PX)
                u[-1, -1] += prior[1] / fs**2
                g[-1] += prior[1] * math.log(fs / max(prior[0], MIN_FOCAL_PX)) / fs
            wd[-1] = _scatter_sum(pi, np.einsum("mk,mkj->mj", j_f * w[:, None], j_x), npt)
        wflat = wd.reshape(ncp, -1)
        improved = False
        for _try in range(8):
            ud = u + lam * np.diag(np.diag(u) + LM_DAMPING_FLOOR)
            vd = v_blk + lam * (v_blk * np.eye(3)[None] + LM_DAMPING_FLOOR * np.eye(3)[None])
            try:
                vinv = np.linalg.inv(vd)
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            wv = np.matmul(wd.transpose(1, 0, 2), vinv).transpose(1, 0, 2).reshape(ncp, -1)
            schur = ud - wv @ wflat.T
            rhs = -g + wv @ g_p.ravel()
            try:
                dc = np.linalg.solve(schur, rhs) if ncp else np.zeros(0)
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            back = (wflat.T @ dc).reshape(npt, 3)
            dp = -np.einsum("nij,nj->ni", vinv, g_p + back)
            r2, t2, x2, f2 = rr.copy(), tt.copy(), xx.copy(), f
            if nc:
                d6 = dc[: 6 * nc].reshape(-1, 6)
                r2[cams] = rodrigues(d6[:, :3]) @ rr[cams]
                t2[cams] = tt[cams] + d6[:, 3:]
            x2[pts] = xx[pts] + dp
            if free_focal:
                f2 = max(f + float(dc[-1]), MIN_FOCAL_PX)
            new = evaluate(r2, t2, x2, f2)
            if np.isfinite(new[0]) and new[0] < cost:
                rel = (cost - new[0]) / max(cost, NORM_FLOOR)
                rr, tt, xx, f = r2, t2, x2, f2
                cost, res, n, front, rx, xc, zs, q = new
                lam = max(lam / 3.0, 1e-9)
                improved = True
                break
            lam *= 5.0
        if not improved or rel < 1e-7:
            break
    rec.R, rec.t, rec.f = rr, tt, float(f)
    rec.X[pts] = xx[pts]
    return cost / max(m, MIN_COUNT)


def _scatter_sum(index: np.ndarray, values: np.ndarray, n: int) -> np.ndarray:
    """Row sums by group: out[g] = sum of values[index == g]; values (m,k) -> (n,k)."""
    from scipy.sparse import csr_matrix

    if len(index) == 0:
        return np.zeros((n, values.shape[1]))
    agg = csr_matrix((np.ones(len(index)), (index, np.arange(len(index)))), shape=(n, len(index)))
    return np.asarray(agg @ values)


class Reconstruction:
    """Incremental reconstruction state: OpenCV world-to-camera R (n,3,3), t (n,3); points X."""

    def __init__(self, n_cams: int, n_tracks: int, f: float, cx: float, cy: float):
        self.f, self.cx, self.cy = f, cx, cy
        self.R = np.tile(np.eye(3), (n_cams, 1, 1))
        self.t = np.zeros((n_cams, 3))
        self.reg = np.zeros(n_cams, bool)
        self.X = np.zeros((n_tracks, 3))
        self.hasX = np.zeros(n_tracks, bool)
        self.fixed = 0

    @property
    def k(self) -> np.ndarray:
        return intrinsics(self.f, self.f, self.cx, self.cy)

    def residuals(self, cam: np.ndarray, trk: np.ndarray, uv: np.ndarray) -> np.ndarray:
        """Reprojection error (M,) px of observations; inf behind the camera."""
        xc = np.einsum("mij,mj->mi", self.R[cam], self.X[trk]) + self.t[cam]
        z = xc[:, 2]
        front = z > MIN_DEPTH
        safe = np.where(front, z, 1.0)
        p = np.stack([self.f * xc[:, 0] / safe + self.cx, self.f * xc[:, 1] / safe + self.cy], 1)
        return np.where(front, np.linalg.norm(p - uv, axis=1), np.inf)
