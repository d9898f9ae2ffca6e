"""Probe: how well does a clip's background geometry observe the focal? (issue 23, item 2)

    python bench/probe_focal_observability.py [--out bench/results]

Part 1, ideal tracks. Cameras of wildsmoke.suite.synthetic's paths (64 frames, 128 px, 16
evenly spaced views), points on its ground (y = 0) and cylinder (radius 6), exact projections
plus Gaussian noise of NOISES px. Bundle adjustment (wildsmoke.cameras.bundle_adjustment, no
focal prior) from the true poses and points: the RMS reprojection error at a focal held at
each of FACTORS x the true one, and where the focal goes when it is free, started at 0.96.

Part 2, real tracks. Made scene o201 (seed 201, orbit, photo background, lossless frames),
the Lucas-Kanade tracks of wildsmoke.cameras.tracks on every frame. Each track's 3D point
from its first observation, by intersecting the true ray with the ground or the cylinder;
its exact projections in the later frames against the tracked ones: the error by surface and
its radial component (positive: away from the image centre). Then the free-focal bundle
adjustment (as in part 1) on the same observations: exact, exact + 0.05 px noise, tracked,
and tracked on the cylinder alone. Writes focal_observability.md and .json.
"""

import argparse
import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from wildsmoke.cameras.bundle_adjustment import Reconstruction, bundle_adjust  # noqa: E402
from wildsmoke.cameras.model import CameraConfig  # noqa: E402
from wildsmoke.cameras.tracks import klt_tracks  # noqa: E402
from wildsmoke.core.geometry import F_FLIP  # noqa: E402
from wildsmoke.io.provenance import measurement_origin  # noqa: E402
from wildsmoke.suite.synthetic import CYLINDER_RADIUS, SceneSpec, camera_path, intrinsics, synthesize  # noqa: E402

FACTORS = (0.9, 0.95, 0.97, 1.0, 1.03, 1.05, 1.1)
NOISES = (0.0, 0.3)
START = 0.96  # the free focal starts here, x the true one (the builtin's prior is 1.2 / 1.25 of it)
PATHS = {
    "orbit 60 deg": {},
    "orbit 20 deg": {"azimuth_deg": (-85.0, -65.0)},
    "rising 2-28 deg": {"camera": "rising", "pitch_deg": (2.0, 28.0)},
    "handheld": {"camera": "handheld"},
    "dolly 2.5-1.7": {"camera": "dolly", "radius": (2.5, 1.7)},
}


def adjust(w2c, k, x, cam, trk, uv, focal, free):
    """Bundle adjustment from the true poses w2c (n,4,4) and points x at ``focal`` px; (focal, RMS px)."""
    rec = Reconstruction(len(w2c), len(x), focal, k[0, 2] - 0.5, k[1, 2] - 0.5)
    rec.R, rec.t, rec.X = w2c[:, :3, :3].copy(), w2c[:, :3, 3].copy(), x.copy()
    rec.reg[:], rec.hasX[:] = True, True
    bundle_adjust(rec, cam, trk, uv, CameraConfig(), 60, False)
    if free:
        bundle_adjust(rec, cam, trk, uv, CameraConfig(), 200, True)
    return rec.f, float(np.sqrt(np.mean(rec.residuals(cam, trk, uv) ** 2)))


def project(w2c, k, x, cam, trk):
    xc = np.einsum("mij,mj->mi", w2c[cam, :3, :3], x[trk]) + w2c[cam, :3, 3]
    return xc[:, :2] / xc[:, 2:] * k[0, 0] + k[:2, 2] - 0.5


def background_points(rng, n):
    a, r = rng.uniform(0, 2 * np.pi, n), CYLINDER_RADIUS * np.sqrt(rng.uniform(0, 1, n))
    ground = np.stack([r * np.cos(a), np.zeros(n), r * np.sin(a)], 1)
    b = rng.uniform(0, 2 * np.pi, n)
    wall = np.stack([CYLINDER_RADIUS * np.cos(b), rng.uniform(0, 4, n), CYLINDER_RADIUS * np.sin(b)], 1)
    return np.concatenate([ground, wall])


def ideal(rng) -> dict:
    out = {}
    for name, kw in PATHS.items():
        spec = SceneSpec(frames=64, size=128, seed=1, **kw)
        k = intrinsics(spec.size)
        views = np.linspace(0, spec.frames - 1, 16).astype(int)
        w2c = np.linalg.inv(camera_path(spec, np.random.default_rng(1))[views] @ F_FLIP)
        x = background_points(rng, 3000)
        cam = np.repeat(np.arange(len(views)), len(x))
        trk = np.tile(np.arange(len(x)), len(views))
        xc = np.einsum("mij,mj->mi", w2c[cam, :3, :3], x[trk]) + w2c[cam, :3, 3]
        uv = project(w2c, k, x, cam, trk)
        seen = (xc[:, 2] > 0.1) & np.all((uv > 0) & (uv < spec.size), axis=1)
        seen &= np.bincount(trk[seen], minlength=len(x))[trk] >= 2
        cam, trk, uv = cam[seen], trk[seen], uv[seen]
        for noise in NOISES:
            obs = uv + noise * rng.normal(size=uv.shape)
            rms = {f: adjust(w2c, k, x, cam, trk, obs, f * k[0, 0], False)[1] for f in FACTORS}
            free = adjust(w2c, k, x, cam, trk, obs, START * k[0, 0], True)[0] / k[0, 0]
            out[f"{name}, noise {noise} px"] = {"rms_px_at_focal": rms, "free_focal": free}
            print(name, noise, out[f"{name}, noise {noise} px"], flush=True)
    return out


def tracked(rng) -> dict:
    scene = synthesize(SceneSpec(frames=64, size=128, seed=201))
    gt = scene.gt
    frames = scene.video.astype(np.float32) / 255.0
    smoke = gt["alpha_input"].astype(np.float32) > 0.02
    t_n = len(frames)
    cam, trk, uv, n_tracks = klt_tracks(frames, smoke, np.arange(t_n), CameraConfig())
    k, c2w_cv = gt["K"].astype(np.float64), gt["c2w"] @ F_FLIP
    w2c = np.linalg.inv(c2w_cv)
    first = np.full(n_tracks, -1)
    for i in np.argsort(cam, kind="stable"):
        if first[trk[i]] < 0:
            first[trk[i]] = i
    x = np.zeros((n_tracks, 3))
    on_ground = np.zeros(n_tracks, bool)
    for tr, i in enumerate(first):
        c = cam[i]
        d = c2w_cv[c, :3, :3] @ np.array([(uv[i, 0] + 0.5 - k[0, 2]) / k[0, 0], (uv[i, 1] + 0.5 - k[1, 2]) / k[1, 1], 1.0])
        o = c2w_cv[c, :3, 3]
        a, b, cc = d[0] ** 2 + d[2] ** 2, 2 * (o[0] * d[0] + o[2] * d[2]), o[0] ** 2 + o[2] ** 2 - CYLINDER_RADIUS**2
        s_wall = (-b + np.sqrt(b * b - 4 * a * cc)) / (2 * a)
        s_ground = -o[1] / d[1] if d[1] < 0 else np.inf
        on_ground[tr] = s_ground < s_wall
        x[tr] = o + min(s_wall, s_ground) * d
    exact = project(w2c, k, x, cam, trk)
    later = np.ones(len(cam), bool)
    later[first] = False
    err = uv - exact
    radial_dir = (uv - (k[:2, 2] - 0.5)) / np.maximum(np.linalg.norm(uv - (k[:2, 2] - 0.5), axis=1, keepdims=True), 1e-9)
    out = {"tracks": int(n_tracks), "observations": int(len(cam))}
    for surface, sel in (("ground", on_ground[trk] & later), ("cylinder", ~on_ground[trk] & later)):
        n = np.linalg.norm(err[sel], axis=1)
        out[surface] = {
            "observations": int(sel.sum()),
            "median_px": float(np.median(n)),
            "p90_px": float(np.percentile(n, 90)),
            "radial_mean_px": float(np.mean((err[sel] * radial_dir[sel]).sum(1))),
        }
    wall = ~on_ground[trk]
    for label, sel, obs in (
        ("exact", slice(None), exact),
        ("exact + 0.05 px noise", slice(None), exact + 0.05 * rng.normal(size=exact.shape)),
        ("tracked", slice(None), uv),
        ("tracked, cylinder only", wall, uv),
    ):
        f = adjust(w2c, k, x, cam[sel], trk[sel], obs[sel], START * k[0, 0], True)[0] / k[0, 0]
        out[f"free focal, {label}"] = f
    print(out, flush=True)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=REPO / "bench" / "results")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    part1, part2 = ideal(rng), tracked(rng)
    origin = measurement_origin(REPO)
    lines = [
        "# Probe: does the background geometry observe the focal?",
        "",
        f"`python bench/probe_focal_observability.py`; commit {origin['commit']}, {origin['machine']}, {origin['date']}.",
        "",
        "## 1. Ideal tracks (16 views, points on the ground and the cylinder, exact projections + noise)",
        "",
        "| path, noise | " + " | ".join(f"RMS px at {f} f" for f in FACTORS) + f" | free focal from {START} f |",
        "|---|" + "---|" * (len(FACTORS) + 1),
    ]
    for name, r in part1.items():
        rms = " | ".join(f"{r['rms_px_at_focal'][f]:.3f}" for f in FACTORS)
        lines.append(f"| {name} | {rms} | {r['free_focal']:.4f} |")
    lines += [
        "",
        "## 2. Real tracks (made scene o201, Lucas-Kanade on every frame)",
        "",
        f"{part2['tracks']} tracks, {part2['observations']} observations.",
        "",
        "| surface | observations | error median px | p90 px | mean radial px |",
        "|---|---|---|---|---|",
    ]
    for surface in ("ground", "cylinder"):
        r = part2[surface]
        lines.append(
            f"| {surface} | {r['observations']} | {r['median_px']:.3f} | {r['p90_px']:.3f} | {r['radial_mean_px']:+.3f} |"
        )
    lines += ["", "| observations | free focal / true |", "|---|---|"]
    lines += [f"| {key[len('free focal, ') :]} | {v:.4f} |" for key, v in part2.items() if key.startswith("free focal")]
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "focal_observability.md").write_text("\n".join(lines) + "\n")
    (args.out / "focal_observability.json").write_text(
        json.dumps({"origin": origin, "ideal": part1, "tracked": part2}, indent=2, default=str)
    )


if __name__ == "__main__":
    main()
