"""Cameras and initial smoke points (wildsmoke.cameras).

Fast tests build their own scenes: a known camera orbit around a spherical "smoke" blob inside
a large background sphere, ray-cast into a DUSt3R-style npz in the OpenCV convention. The slow
tests read ../shared/data and assert the acceptance figures on dev_light.
"""

import cv2
import numpy as np
import pytest

from tests.conftest import SHARED_DATA
from wildsmoke.cameras.dust3r import from_dust3r
from wildsmoke.cameras.evaluation import evaluate_cameras, plot_cameras
from wildsmoke.cameras.model import CameraConfig
from wildsmoke.cameras.points import multiview_vote, vertical_axis_depths
from wildsmoke.cameras.sfm import builtin
from wildsmoke.cameras.transforms import from_transforms
from wildsmoke.cameras.world import voxel_downsample
from wildsmoke.core.geometry import (
    apply_similarity,
    camera_rays_gl,
    intrinsics,
    lift_gl,
    opencv_to_opengl,
    pixel_bins,
    pixel_indices,
    project_gl,
    rotation_angle_deg,
    umeyama,
)

SMOKE_CENTRE = np.array([0.0, 0.3, 0.0])
SMOKE_RADIUS = 0.3
BACKGROUND_RADIUS = 6.0


def look_at_gl(eye, target, up=(0.0, 1.0, 0.0)):
    """OpenGL camera-to-world looking from eye at target (camera -z towards the target)."""
    eye, target, up = (np.asarray(v, float) for v in (eye, target, up))
    back = eye - target
    back /= np.linalg.norm(back)
    right = np.cross(up, back)
    right /= np.linalg.norm(right)
    cam_up = np.cross(back, right)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = right, cam_up, back, eye
    return m


def orbit(n=12, radius=2.0, height=0.6, az0=-100.0, az1=-40.0, target=SMOKE_CENTRE):
    """(n,4,4) OpenGL cameras on an arc, pitched down at the smoke."""
    az = np.radians(np.linspace(az0, az1, n))
    return np.stack([look_at_gl([radius * np.cos(a), height, radius * np.sin(a)], target) for a in az])


def ray_sphere(origins, dirs, centre, radius, far=False):
    """Distance along unit rays to a sphere (front hit, or the far hit); inf where missed."""
    oc = origins - centre
    b = np.einsum("...i,...i->...", dirs, oc)
    c = np.einsum("...i,...i->...", oc, oc) - radius**2
    disc = b * b - c
    sq = np.sqrt(np.maximum(disc, 0.0))
    t = -b + sq if far else -b - sq
    return np.where((disc > 0) & (t > 0), t, np.inf)


def render_scene(c2w_gl, k, width, height):
    """Per frame: points (T,h,w,3) GL world (smoke front surface, else background sphere) and
    smoke masks (T,h,w) bool."""
    j, i = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    uv = np.stack([j.ravel(), i.ravel()], 1)
    pts, masks = [], []
    for cam in c2w_gl:
        d = camera_rays_gl(cam, k, uv)
        o = np.broadcast_to(cam[:3, 3], d.shape)
        ts = ray_sphere(o, d, SMOKE_CENTRE, SMOKE_RADIUS)
        tb = ray_sphere(o, d, np.zeros(3), BACKGROUND_RADIUS, far=True)
        hit = np.isfinite(ts)
        t = np.where(hit, ts, tb)
        pts.append((o + d * t[:, None]).reshape(height, width, 3))
        masks.append(hit.reshape(height, width))
    return np.stack(pts), np.stack(masks)


def make_dust3r(c2w_gl, k, width, height, scale=0.7, smoke_conf=3.0, bg_conf=6.0):
    """A synthetic dust3r.npz (dict) in DUSt3R's convention: OpenCV cam-to-world in the frame
    of camera 0, scaled; plus the masks (T,h,w) float."""
    pts_gl, masks = render_scene(c2w_gl, k, width, height)
    c2w_cv = opencv_to_opengl(c2w_gl)  # F C F is its own inverse
    to_d = np.linalg.inv(c2w_cv[0])
    poses = to_d[None] @ c2w_cv
    poses[:, :3, 3] *= scale
    flip = np.array([1.0, -1.0, -1.0])
    x = (pts_gl * flip) @ to_d[:3, :3].T + to_d[:3, 3]
    conf = np.where(masks, smoke_conf, bg_conf)
    n = len(c2w_gl)
    return {
        "poses": poses.astype(np.float32),
        "focals": np.full(n, k[0, 0], np.float32),
        "pp": np.tile([k[0, 2], k[1, 2]], (n, 1)).astype(np.float32),
        "pts3d": (x * scale).astype(np.float16),
        "conf": conf.astype(np.float16),
    }, masks.astype(np.float32)


@pytest.fixture(scope="module")
def scene():
    width, height = 64, 48
    k = intrinsics(60.0, 60.0, width / 2, height / 2)
    gt = orbit()
    npz, masks = make_dust3r(gt, k, width, height)
    return {"gt": gt, "k": k, "w": width, "h": height, "npz": npz, "masks": masks}


def run_dust3r(scene, masks=None, working=None, **kw):
    d = scene["npz"]
    return from_dust3r(
        d["poses"],
        d["focals"],
        d["pp"],
        d["pts3d"],
        d["conf"],
        scene["masks"] if masks is None else masks,
        working or (scene["w"], scene["h"]),
        **kw,
    )


def inside_sphere_after_alignment(cam, gt):
    s, r, t = umeyama(cam.c2w[:, :3, 3], gt[:, :3, 3])
    p = cam.points @ (s * r).T + t
    return float(np.mean(np.linalg.norm(p - SMOKE_CENTRE, axis=1) <= SMOKE_RADIUS * 1.02))


# ---------------------------------------------------------------------------------------------
def test_flip_gives_opengl_camera_looking_at_origin():
    # DUSt3R camera at z = -2 in its (OpenCV, y down) world, looking along +z at the origin
    cv = np.eye(4)
    cv[:3, 3] = [0.0, 0.0, -2.0]
    gl = opencv_to_opengl(cv)
    assert np.allclose(gl[:3, 3], [0.0, 0.0, 2.0])
    assert np.allclose(-gl[:3, 2], [0.0, 0.0, -1.0])  # looks along -z, towards the origin
    assert np.allclose(gl[:3, 1], [0.0, 1.0, 0.0])  # camera up = world up
    k = intrinsics(100.0, 100.0, 32.0, 24.0)
    uv, depth = project_gl(np.array([[0.0, 0.0, 0.0], [0.0, 0.5, 0.0]]), gl, k)
    assert np.allclose(uv[0], [32.0, 24.0]) and depth[0] == pytest.approx(2.0)
    assert uv[1, 1] < 24.0  # a point above the origin (y' = -y_cv up) is higher in the image
    # the same point through the OpenCV camera, with x' = diag(1,-1,-1) x
    x_cv = np.array([0.0, -0.5, 0.0])
    xc = x_cv - cv[:3, 3]
    assert np.allclose(uv[1], [100 * xc[0] / xc[2] + 32, 100 * xc[1] / xc[2] + 24])


def test_lift_inverts_project(scene):
    rng = np.random.default_rng(0)
    cam, k = scene["gt"][3], scene["k"]
    uv = rng.uniform(0, [scene["w"], scene["h"]], (50, 2))
    depth = rng.uniform(0.5, 5.0, 50)
    back_uv, back_depth = project_gl(lift_gl(uv, depth, cam, k), cam, k)
    np.testing.assert_allclose(back_uv, uv, atol=1e-9)
    np.testing.assert_allclose(back_depth, depth, rtol=1e-12)


def test_dust3r_recovers_cameras_and_points(scene):
    cam = run_dust3r(scene)
    assert cam.backend == "dust3r"
    assert cam.c2w.shape == (12, 4, 4) and cam.K.shape == (12, 3, 3)
    assert 100 <= len(cam.points) <= 300
    assert np.all(np.isfinite(cam.c2w)) and np.all(np.isfinite(cam.points))
    e = evaluate_cameras(cam.c2w, cam.K, cam.points, scene["gt"], scene["k"], np.zeros((4, 4, 4)), np.zeros(3), 1.0)
    assert e["centre_err_max_rel"] < 1e-3
    assert e["rot_err_max_deg"] < 0.05 and e["rel_rot_err_max_deg"] < 0.05
    assert e["focal_err_max_rel"] < 1e-6
    assert inside_sphere_after_alignment(cam, scene["gt"]) >= 0.9
    # the points are the smoke of frame 0: they project inside its mask
    uv, depth = project_gl(cam.points, cam.c2w[0], cam.K[0])
    col, row = np.floor(uv[:, 0]).astype(int), np.floor(uv[:, 1]).astype(int)
    ok = (col >= 0) & (col < scene["w"]) & (row >= 0) & (row < scene["h"]) & (depth > 0)
    assert ok.all() and scene["masks"][0][row, col].mean() > 0.95


def test_dust3r_frame_points_lie_on_each_frames_smoke_surface(scene):
    cam = run_dust3r(scene)
    assert len(cam.frame_points) == len(scene["gt"])
    s, r, t = umeyama(cam.c2w[:, :3, 3], scene["gt"][:, :3, 3])
    for f, pts in enumerate(cam.frame_points):
        assert 50 <= len(pts) <= CameraConfig().frame_points and np.all(np.isfinite(pts))
        uv, depth = project_gl(pts, cam.c2w[f], cam.K[f])
        col, row = np.floor(uv[:, 0]).astype(int), np.floor(uv[:, 1]).astype(int)
        assert (depth > 0).all() and scene["masks"][f][row.clip(0, scene["h"] - 1), col.clip(0, scene["w"] - 1)].mean() > 0.95
        radius = np.linalg.norm(pts @ (s * r).T + t - SMOKE_CENTRE, axis=1)  # on the sphere's surface
        np.testing.assert_allclose(radius, SMOKE_RADIUS, rtol=0.02)


def test_dust3r_frame_points_drop_the_background_seen_through_a_mask(scene):
    # Masks one pixel too wide: their rim shows the background sphere, several times farther away.
    grown = np.stack([cv2.dilate(m.astype(np.uint8), np.ones((3, 3), np.uint8)) for m in scene["masks"]]).astype(np.float32)
    cam = run_dust3r(scene, masks=grown)
    s, r, t = umeyama(cam.c2w[:, :3, 3], scene["gt"][:, :3, 3])
    for pts in cam.frame_points:
        radius = np.linalg.norm(pts @ (s * r).T + t - SMOKE_CENTRE, axis=1)
        assert radius.max() < 1.1 * SMOKE_RADIUS
    assert all(len(p) == 0 for p in run_dust3r(scene, config=CameraConfig(frame_points=0)).frame_points)


def test_dust3r_depth_lifts_each_pixel_to_the_surface_it_sees(scene):
    cam = run_dust3r(scene)
    t, h, w = len(scene["gt"]), scene["h"], scene["w"]
    assert cam.depth.shape == (t, h, w) and cam.depth.dtype == np.float32
    assert np.isfinite(cam.depth).all() and (cam.depth > 0).all()  # every conf (3 and 6) is above 2
    truth, _ = render_scene(scene["gt"], scene["k"], w, h)  # the surface points, ground-truth world
    s, r, t_ = umeyama(cam.c2w[:, :3, 3], scene["gt"][:, :3, 3])
    j, i = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    uv = np.stack([j.ravel(), i.ravel()], 1)
    for f in range(0, t, 5):
        rays = camera_rays_gl(cam.c2w[f], cam.K[f], uv)
        along = -(rays @ cam.c2w[f, :3, :3])[:, 2]  # view-axis component of each unit ray
        lifted = cam.c2w[f, :3, 3] + rays * (cam.depth[f].ravel() / along)[:, None]
        np.testing.assert_allclose(lifted @ (s * r).T + t_, truth[f].reshape(-1, 3), atol=0.02)  # float16 pointmaps
    low = dict(scene["npz"])
    low["conf"] = low["conf"].copy()
    low["conf"][:, :, :10] = 1.5
    unsure = from_dust3r(low["poses"], low["focals"], low["pp"], low["pts3d"], low["conf"], scene["masks"], (w, h))
    assert np.isnan(unsure.depth[:, :, :10]).all() and np.isfinite(unsure.depth[:, :, 10:]).all()
    big = run_dust3r(scene, working=(2 * w, 2 * h))  # nearest pixel: no depth blended across an edge
    assert big.depth.shape == (t, 2 * h, 2 * w)
    np.testing.assert_allclose(big.depth[:, ::2, ::2], cam.depth, rtol=1e-6)


def test_intrinsics_rescale_to_working_size(scene):
    cam = run_dust3r(scene, working=(128, 96))
    assert cam.width == 128 and cam.height == 96
    assert np.allclose(cam.K[:, 0, 0], 120.0) and np.allclose(cam.K[:, 1, 1], 120.0)
    assert np.allclose(cam.K[:, 0, 2], 64.0) and np.allclose(cam.K[:, 1, 2], 48.0)
    # masks given at the working size are resized to the pointmap size
    big = np.stack([cv2.resize(m, (128, 96), interpolation=cv2.INTER_NEAREST) for m in scene["masks"]])
    cam2 = run_dust3r(scene, masks=big, working=(128, 96))
    assert 100 <= len(cam2.points) <= 300


def test_normalisation_centroid_origin_mean_distance_one_y_up(scene):
    cam = run_dust3r(scene)
    assert np.allclose(cam.points.mean(0), 0.0, atol=1e-9)
    assert np.linalg.norm(cam.c2w[:, :3, 3], axis=1).mean() == pytest.approx(1.0, abs=1e-9)
    # cameras have no roll: their x axes are horizontal in a levelled world
    assert np.abs(cam.c2w[:, 1, 0]).max() < 1e-3
    assert np.all(cam.c2w[:, 1, 1] > 0.9)  # camera up ~ world up
    fwd0 = -cam.c2w[0, :3, 2]
    assert fwd0[2] < 0 and abs(fwd0[0]) < 1e-6  # camera 0 looks towards -z
    # the similarity maps the source world (after the F flip) to this one
    src_c = opencv_to_opengl(scene["npz"]["poses"].astype(np.float64))[:, :3, 3]
    mapped = src_c @ cam.source_to_world[:3, :3].T + cam.source_to_world[:3, 3]
    assert np.allclose(mapped, cam.c2w[:, :3, 3], atol=1e-6)


@pytest.mark.parametrize("n", [150, 5_000, 60_000])
def test_voxel_downsample_lands_in_range(n):
    rng = np.random.default_rng(n)
    pts = rng.normal(size=(n, 3)) * [1.0, 3.0, 0.2]
    out, voxel, _ = voxel_downsample(pts, 100, 300, 200)
    if n <= 300:
        assert len(out) == n and voxel == 0.0
    else:
        assert 100 <= len(out) <= 300 and voxel > 0
    assert np.all(np.isfinite(out))
    # coincident points (no voxel size can split them) fall back to a random subset
    dup = np.repeat(rng.normal(size=(3, 3)), 400, axis=0)
    out2, _, notes = voxel_downsample(dup, 100, 300, 200)
    assert 100 <= len(out2) <= 300 and notes


def test_low_confidence_follows_documented_fallback(scene):
    d = dict(scene["npz"])
    d["conf"] = np.where(scene["masks"] > 0.5, 1.3, 6.0).astype(np.float16)  # smoke below 2.0
    cam = from_dust3r(d["poses"], d["focals"], d["pp"], d["pts3d"], d["conf"], scene["masks"], (scene["w"], scene["h"]))
    assert any("threshold lowered" in n for n in cam.notes)
    assert 100 <= len(cam.points) <= 300 and np.all(np.isfinite(cam.points))
    assert inside_sphere_after_alignment(cam, scene["gt"]) >= 0.9


def test_too_few_smoke_pixels_are_padded(scene):
    tiny = np.zeros_like(scene["masks"])
    ys, xs = np.nonzero(scene["masks"][0] > 0.5)
    sel = np.argsort((ys - ys.mean()) ** 2 + (xs - xs.mean()) ** 2)[:20]
    tiny[0, ys[sel], xs[sel]] = 1.0
    cam = run_dust3r(scene, masks=tiny)
    assert any("padded" in n for n in cam.notes)
    assert 100 <= len(cam.points) <= 300 and np.all(np.isfinite(cam.points))


def test_empty_mask_frames(scene):
    masks = scene["masks"].copy()
    masks[0] = 0.0  # the reference frame is empty: the next frame with smoke is used
    cam = from_dust3r(
        *(scene["npz"][k] for k in ("poses", "focals", "pp", "pts3d", "conf")),
        masks,
        (scene["w"], scene["h"]),
        config=CameraConfig(point_frames=2),
    )
    assert 100 <= len(cam.points) <= 300
    assert inside_sphere_after_alignment(cam, scene["gt"]) >= 0.9
    empty = np.zeros_like(scene["masks"])
    cam = run_dust3r(scene, masks=empty)
    assert any("no smoke pixel" in n for n in cam.notes)
    assert 100 <= len(cam.points) <= 300
    assert np.all(np.isfinite(cam.points)) and np.all(np.isfinite(cam.c2w))


def test_mismatched_frames_raise_naming_the_array(scene):
    d = scene["npz"]
    with pytest.raises(ValueError, match="focals"):
        from_dust3r(d["poses"], d["focals"][:-1], d["pp"], d["pts3d"], d["conf"], scene["masks"], (64, 48))
    with pytest.raises(ValueError, match="conf"):
        from_dust3r(d["poses"], d["focals"], d["pp"], d["pts3d"], d["conf"][:-1], scene["masks"], (64, 48))
    with pytest.raises(ValueError, match="masks"):
        from_dust3r(d["poses"], d["focals"], d["pp"], d["pts3d"], d["conf"], scene["masks"][:-2], (64, 48))


def test_dust3r_partly_invalid_file_is_used_for_its_valid_part(scene, tmp_path):
    from wildsmoke.io.dust3r import read_dust3r

    d = {k: v.copy() for k, v in scene["npz"].items()}
    rng = np.random.default_rng(3)
    bad_pts = rng.random(d["conf"].shape) < 0.2
    bad_conf = rng.random(d["conf"].shape) < 0.1
    d["pts3d"][bad_pts] = np.nan
    d["conf"][bad_conf] = np.nan
    np.savez(tmp_path / "dust3r.npz", **d)
    arrays = read_dust3r(tmp_path / "dust3r.npz", len(d["poses"]))
    invalid = bad_pts | bad_conf
    assert arrays.valid_fraction == pytest.approx(1 - invalid.mean())
    cam = from_dust3r(**arrays, masks=scene["masks"], working_size=(scene["w"], scene["h"]))
    assert 100 <= len(cam.points) <= 300 and np.all(np.isfinite(cam.points))
    assert all(np.all(np.isfinite(p)) and len(p) > 0 for p in cam.frame_points)
    assert inside_sphere_after_alignment(cam, scene["gt"]) >= 0.9
    # depth: NaN exactly at the dropped pixels and the unconfident ones, finite elsewhere
    confident = np.asarray(d["conf"], np.float64) > 2.0
    assert np.isnan(cam.depth[invalid]).all()
    assert np.isfinite(cam.depth[~invalid & confident]).all()
    clean = run_dust3r(scene)
    s, r, t = umeyama(cam.c2w[:, :3, 3], clean.c2w[:, :3, 3])
    assert np.abs(s * r @ cam.c2w[:, :3, 3].T + t[:, None] - clean.c2w[:, :3, 3].T).max() < 1e-6


def test_dust3r_never_keeps_a_pixel_whose_confidence_is_not_finite(scene):
    # every smoke pixel below the threshold: the fallback keeps every masked pixel, but not one
    # whose confidence is NaN (here the right half of each smoke region, its points pushed far away)
    d = {k: v.copy() for k, v in scene["npz"].items()}
    smoke = scene["masks"] > 0.5
    d["conf"] = np.where(smoke, 1.0, 6.0).astype(np.float16)
    cols = np.arange(scene["w"])[None, None, :]
    centre = np.array([np.nonzero(m)[1].mean() for m in smoke])[:, None, None]
    far = smoke & (cols > centre)
    d["pts3d"][far] *= 4.0
    d["conf"][far] = np.nan
    cam = from_dust3r(
        d["poses"],
        d["focals"],
        d["pp"],
        d["pts3d"],
        d["conf"],
        scene["masks"],
        (scene["w"], scene["h"]),
        config=CameraConfig(consistency_vote=0.0),
    )
    assert any("kept every masked pixel" in n for n in cam.notes)
    assert np.all(np.isfinite(cam.points))
    assert inside_sphere_after_alignment(cam, scene["gt"]) >= 0.9


def test_dust3r_note_says_when_the_masks_have_smoke_but_no_finite_point(scene):
    d = {k: v.copy() for k, v in scene["npz"].items()}
    d["pts3d"][scene["masks"] > 0.5] = np.nan
    cam = from_dust3r(d["poses"], d["focals"], d["pp"], d["pts3d"], d["conf"], scene["masks"], (scene["w"], scene["h"]))
    assert any("no finite pointmap pixel inside the smoke masks" in n for n in cam.notes)
    assert not any("no smoke pixel in any mask" in n for n in cam.notes)


def test_transforms_static_camera_and_orbit(scene):
    w, h = scene["w"], scene["h"]
    angle = 2 * np.arctan(0.5 * w / 60.0)
    # a static camera: one view, the silhouette spread at the world origin's depth
    static = np.repeat(scene["gt"][:1], 6, axis=0)
    _, masks = render_scene(static, scene["k"], w, h)
    cam = from_transforms(scene["gt"][0], angle, (w, h), (2 * w, 2 * h), masks.astype(np.float32))
    assert np.allclose(cam.K[:, 0, 0], 120.0) and np.allclose(cam.K[:, 0, 2], w)
    assert any("single-view fallback" in n for n in cam.notes)
    assert 100 <= len(cam.points) <= 300 and np.all(np.isfinite(cam.points))
    uv, _ = project_gl(cam.points, cam.c2w[0], cam.K[0])
    big = cv2.resize(masks[0].astype(np.uint8), (2 * w, 2 * h), interpolation=cv2.INTER_NEAREST)
    assert big[np.floor(uv[:, 1]).astype(int), np.floor(uv[:, 0]).astype(int)].mean() > 0.95
    # moving calibrated cameras: the smoke's axis is triangulated
    cam = from_transforms(scene["gt"], angle, (w, h), (w, h), scene["masks"])
    assert any("axis triangulated" in n for n in cam.notes)
    assert inside_sphere_after_alignment(cam, scene["gt"]) >= 0.9
    with pytest.raises(ValueError, match="transform_matrices"):
        from_transforms(scene["gt"][:3], angle, (w, h), (w, h), scene["masks"])


def rotating_clip(n=10, size=80, f=90.0, pan_deg=1.0, tilt_deg=0.3, seed=0):
    """Frames (n,size,size,3) of a camera turning about its centre over a textured plane far
    away (a homography per frame), with a static smoke disc in the image."""
    rng = np.random.default_rng(seed)
    tex = cv2.GaussianBlur(rng.uniform(0, 1, (500, 500, 3)).astype(np.float32), (0, 0), 1.5)
    tex = (tex - tex.min()) / (tex.max() - tex.min())
    kt = np.array([[f, 0, 250], [0, f, 250], [0, 0, 1.0]])
    kc = np.array([[f, 0, size / 2 - 0.5], [0, f, size / 2 - 0.5], [0, 0, 1.0]])
    frames, masks = [], []
    for t in range(n):
        r = cv2.Rodrigues(np.radians([tilt_deg * t, pan_deg * t, 0.0]))[0]
        hm = kt @ r.T @ np.linalg.inv(kc)
        frames.append(cv2.warpPerspective(tex, hm, (size, size), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP))
        m = np.zeros((size, size), np.float32)
        cv2.circle(m, (size // 2, size // 2 + 10), 10, 1.0, -1)
        masks.append(m)
    return np.clip(np.array(frames), 0, 1), np.array(masks)


def test_builtin_pure_rotation_falls_back_without_nan():
    frames, masks = rotating_clip()
    cam = builtin(frames, masks)
    assert cam.backend == "builtin"
    assert any("rotation-only fallback" in n for n in cam.notes)
    assert cam.depth is None and "no baseline: no plane-sweep depth" in cam.notes  # nothing to triangulate
    assert np.all(np.isfinite(cam.c2w)) and np.all(np.isfinite(cam.K)) and np.all(np.isfinite(cam.points))
    assert 100 <= len(cam.points) <= 300
    assert np.ptp(cam.c2w[:, :3, 3], axis=0).max() < 1e-9  # one centre
    turn = rotation_angle_deg(cam.c2w[0, :3, :3].T @ cam.c2w[-1, :3, :3])
    assert turn == pytest.approx(np.hypot(9.0, 2.7), abs=1.0)
    assert cam.K[0, 0, 0] == pytest.approx(90.0, rel=0.1)  # focal from the homographies
    with pytest.raises(ValueError, match="degenerate"):
        builtin(frames, masks, CameraConfig(strict=True))


def test_builtin_static_featureless_and_empty_masks():
    frames, masks = rotating_clip(n=6, pan_deg=0.0, tilt_deg=0.0)
    cam = builtin(frames, masks)
    assert any("barely turns" in n for n in cam.notes)
    assert np.allclose(cam.c2w[:, :3, :3], cam.c2w[:1, :3, :3])
    black = builtin(np.zeros_like(frames), np.zeros_like(masks))
    assert np.all(np.isfinite(black.c2w)) and 100 <= len(black.points) <= 300
    with pytest.raises(ValueError, match="masks"):
        builtin(frames, masks[:-1])


def test_evaluate_is_similarity_invariant_and_plot(scene):
    gt = scene["gt"]
    sim = np.eye(4)
    sim[:3, :3] = 2.5 * cv2.Rodrigues(np.array([0.3, -1.0, 0.2]))[0]
    sim[:3, 3] = [1.0, -2.0, 0.5]
    pts = SMOKE_CENTRE + np.random.default_rng(0).normal(0, 0.05, (150, 3))
    c2w, p = apply_similarity(gt, pts, sim)
    dens = np.zeros((20, 20, 20), np.float32)
    dens[8:12, 8:12, 8:12] = 1.0  # a cube of side 0.4 at the smoke centre
    lo = SMOKE_CENTRE - 0.5
    e = evaluate_cameras(c2w, scene["k"], p, gt, scene["k"], dens, lo, 0.05)
    assert e["centre_err_max_rel"] < 1e-9 and e["rot_err_max_deg"] < 1e-5
    assert e["rel_rot_err_max_deg"] < 1e-5 and e["focal_err_rel"] == 0.0
    assert e["align_scale"] == pytest.approx(1 / 2.5)
    assert e["points_inside_frac"] > 0.95 and e["points_inside_frac_pose_aligned"] > 0.95
    img = plot_cameras(c2w, p)
    assert img.shape == (256, 512, 3) and img.dtype == np.float32
    assert 0.0 <= img.min() and img.max() <= 1.0 and img.min() < 0.5


def test_pose_alignment_scores_points_the_centres_cannot_place(scene):
    """A straight dolly: the centres fix no rotation about their line, the poses do."""
    eyes = np.stack([np.linspace(-1.0, 1.0, 8), np.full(8, 0.3), np.full(8, 2.0)], axis=1)
    gt = np.stack([look_at_gl(e, e - [0.0, 0.0, 2.0]) for e in eyes])
    truth = np.array([0.0, 0.3, 0.0]) + np.random.default_rng(1).normal(0, 0.05, (150, 3))
    sim = np.eye(4)  # 40 deg about the cameras' line (x axis through y = 0.3, z = 2)
    sim[:3, :3] = cv2.Rodrigues(np.array([np.radians(40.0), 0.0, 0.0]))[0]
    sim[:3, 3] = eyes[0] - sim[:3, :3] @ eyes[0]
    c2w, p = apply_similarity(gt, truth, sim)
    assert np.allclose(c2w[:, :3, 3], gt[:, :3, 3])  # the same centres
    dens = np.zeros((20, 20, 20), np.float32)
    dens[8:12, 8:12, 8:12] = 1.0
    e = evaluate_cameras(c2w, scene["k"], p, gt, scene["k"], dens, np.array([0.0, 0.3, 0.0]) - 0.5, 0.05)
    assert e["points_inside_frac"] < 0.05
    assert e["points_inside_frac_pose_aligned"] > 0.95


# ---------------------------------------------------------------------------------------------
# Acceptance on the shared synthetic scene (slow)
def load_scene(name):
    gt = np.load(SHARED_DATA / name / "gt.npz")
    masks = (gt["alpha_input"].astype(np.float32) > 0.03).astype(np.float32)
    return gt, masks


def load_frames(name):
    cap = cv2.VideoCapture(str(SHARED_DATA / name / "video.mp4"))
    frames = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        frames.append(f[..., ::-1])
    return np.array(frames).astype(np.float32) / 255.0


@pytest.mark.slow
def test_dust3r_acceptance_dev_light():
    gt, masks = load_scene("dev_light")
    d = np.load(SHARED_DATA / "dev_light" / "dust3r.npz")
    cam = from_dust3r(d["poses"], d["focals"], d["pp"], d["pts3d"], d["conf"], masks, (128, 128))
    e = evaluate_cameras(
        cam.c2w, cam.K, cam.points, gt["c2w"], gt["K"], gt["density"], gt["grid_lo"], float(gt["voxel"]), density_frame=0
    )
    assert e["centre_err_max_rel"] <= 0.01
    assert e["rot_err_max_deg"] <= 0.5
    assert e["focal_err_max_rel"] <= 0.01
    assert e["points_inside_frac"] >= 0.9
    assert 100 <= e["points"] <= 300


@pytest.mark.slow
def test_builtin_acceptance_dev_light():
    gt, masks = load_scene("dev_light")
    cv2.setNumThreads(1)
    cam = builtin(load_frames("dev_light"), masks)
    e = evaluate_cameras(
        cam.c2w, cam.K, cam.points, gt["c2w"], gt["K"], gt["density"], gt["grid_lo"], float(gt["voxel"]), density_frame=0
    )
    assert e["rel_rot_err_median_deg"] <= 1.0  # measured 0.29 (COLMAP, five runs)
    assert e["focal_err_rel"] <= 0.02  # measured 0.006
    assert e["points_inside_frac_pose_aligned"] >= 0.85  # measured 0.99
    assert 100 <= e["points"] <= 300


def test_pixel_bins_keeps_the_points_in_front_and_inside_with_their_pixel_and_depth():
    K = np.array([[50.0, 0, 4.0], [0, 50.0, 3.0], [0, 0, 1]])
    c2w = np.eye(4)  # at the origin looking along -z
    points = np.array(
        [
            [0.0, 0.0, -2.0],  # the principal point: pixel (col 4, row 3), depth 2
            [-0.16, 0.12, -2.0],  # u = 4 - 4 = 0, v = 3 - 3 = 0: the corner pixel (0, 0)
            [0.0, 0.0, 2.0],  # behind the camera
            [0.0, 0.0, 0.0],  # on the camera centre
            [1.0, 0.0, -2.0],  # u = 29: right of the 8 px wide image
        ]
    )
    index, depth = pixel_bins(points, c2w, K, height=6, width=8)
    assert index.tolist() == [3 * 8 + 4, 0] and np.allclose(depth, [2.0, 2.0])
    every, depths, inside = pixel_indices(points, c2w, K, height=6, width=8)
    assert inside.tolist() == [True, True, False, False, False]
    assert every.tolist() == [3 * 8 + 4, 0, 0, 0, 0] and np.allclose(depths[:2], [2.0, 2.0])
    # multiview_vote over two copies of this camera: the first point is in the mask in one of
    # them, the second in both; the rest are seen by neither and get 0
    masks = np.zeros((2, 6, 8), bool)
    masks[0, 3, 4] = True
    masks[:, 0, 0] = True
    vote = multiview_vote(points, np.stack([c2w, c2w]), np.stack([K, K]), masks, dilate_px=0)
    assert np.allclose(vote, [0.5, 1.0, 0.0, 0.0, 0.0])


def test_vertical_axis_depths_put_the_rows_on_a_vertical_line():
    K = np.array([[60.0, 0, 32.0], [0, 60.0, 40.0], [0, 0, 1]])
    pitch = np.radians(17.0)  # looking up, as ScalarFlow's train00 does
    c2w = np.eye(4)
    c2w[:3, :3] = np.array([[1, 0, 0], [0, np.cos(pitch), -np.sin(pitch)], [0, np.sin(pitch), np.cos(pitch)]])
    c2w[:3, 3] = [0.2, -0.1, 3.0]
    depths = vertical_axis_depths(c2w, K, 80, 2.5)
    uv = np.stack([np.full(80, K[0, 2]), np.arange(80) + 0.5], axis=1)
    line = lift_gl(uv, depths, c2w, K)
    assert np.allclose(line[:, [0, 2]], line[0, [0, 2]], atol=1e-9)  # one vertical line
    principal = lift_gl(np.array([[K[0, 2], K[1, 2]]]), np.array([2.5]), c2w, K)[0]
    assert np.allclose(line[0, [0, 2]], principal[[0, 2]])  # through the point on the axis at depth 2.5
    assert np.ptp(depths) > 0.3  # a pitched camera sees it at depths that vary by row
    level = np.eye(4)
    assert np.allclose(vertical_axis_depths(level, K, 80, 2.5), 2.5)
    up = np.eye(4)
    up[:3, :3] = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]])  # looking straight up: no vertical plane faces it
    assert np.allclose(-up[:3, 2], [0, 1, 0]) and np.allclose(vertical_axis_depths(up, K, 80, 2.5), 2.5)


# ---------------------------------------------------------------------------------------------
# The geometry stage: DUSt3R read once, cameras and depth in the flipped DUSt3R world
# ---------------------------------------------------------------------------------------------
def test_geometry_is_the_cameras_and_depth_of_the_dust3r_backend_before_normalisation(scene):
    from wildsmoke.cameras.dust3r import cameras_from_geometry
    from wildsmoke.cameras.pointmaps import dust3r_geometry

    d, w, h = scene["npz"], scene["w"], scene["h"]
    geometry = dust3r_geometry(d["poses"], d["focals"], d["pp"], d["pts3d"], d["conf"], (w, h))
    n = len(d["poses"])
    assert geometry.c2w.shape == (n, 4, 4) and geometry.K.shape == (n, 3, 3) and geometry.depth.shape == (n, h, w)
    assert geometry.depth.dtype == np.float32 and np.isfinite(geometry.depth).all() and (geometry.depth > 0).all()
    np.testing.assert_array_equal(geometry.c2w, opencv_to_opengl(d["poses"]))
    # the backend in one call and in two (the geometry stage, then the cameras stage) agree exactly
    once = run_dust3r(scene)
    twice = cameras_from_geometry(geometry, scene["masks"])
    for name in ("c2w", "K", "points", "source_to_world", "depth"):
        np.testing.assert_array_equal(getattr(once, name), getattr(twice, name), err_msg=name)
    assert once.notes == twice.notes
    # the same depth up to the normalised world's scale: the masks' completion sees the same surfaces
    s = np.cbrt(np.linalg.det(once.source_to_world[:3, :3]))
    np.testing.assert_allclose(once.depth, s * geometry.depth, rtol=1e-6)
    moved, _ = apply_similarity(geometry.c2w, np.zeros((0, 3)), once.source_to_world)
    np.testing.assert_allclose(once.c2w, moved, atol=1e-9)


def test_geometry_depth_keeps_the_threshold_where_the_point_fallback_lowers_it(scene):
    """The one case where the masks' depth differs from the cameras stage's: a smoke too unconfident
    for min_points points lowers the cameras' threshold (their depth gains those pixels), never the geometry's."""
    from wildsmoke.cameras.pointmaps import GeometryConfig, dust3r_geometry

    d = dict(scene["npz"])
    smoke = scene["masks"] > 0.5
    d["conf"] = np.where(smoke, 1.3, 6.0).astype(np.float16)  # smoke below 2.0
    geometry = dust3r_geometry(d["poses"], d["focals"], d["pp"], d["pts3d"], d["conf"], (scene["w"], scene["h"]))
    cam = from_dust3r(d["poses"], d["focals"], d["pp"], d["pts3d"], d["conf"], scene["masks"], (scene["w"], scene["h"]))
    assert any("threshold lowered" in n for n in cam.notes)
    assert np.isnan(geometry.depth[smoke]).all() and np.isfinite(cam.depth[smoke]).all()
    assert np.isfinite(geometry.depth[~smoke]).all()
    with pytest.raises(ValueError, match=r"GeometryConfig\.conf_threshold = 0\.5: expected >= 1"):
        GeometryConfig(0.5)


def _write_frames(tmp_path, n, h, w):
    from wildsmoke.io.h5 import write_h5

    frames = np.full((n, h, w, 3), 0.5, np.float32)
    write_h5(tmp_path / "frames.h5", {"frames": frames}, {"stage": "test"}, attrs={"source_height": h, "source_width": w})
    return tmp_path / "frames.h5"


def _run_cameras(monkeypatch, tmp_path, backend, backend_input, video_name=None):
    """The cameras script on tmp_path's frames.h5 and masks.h5 and one backend's input, writing beside them."""
    from tests.test_annotate import run_stage_script

    run_stage_script(
        monkeypatch,
        "cameras",
        input={"frames": str(tmp_path / "frames.h5"), "masks": str(tmp_path / "masks.h5"), **backend_input},
        output={
            "cameras": str(tmp_path / "cameras.h5"),
            "points": str(tmp_path / "points.h5"),
            "preview": str(tmp_path / "cameras.png"),
        },
        params={"backend": backend, "video_name": video_name, "settings": {}},
        log={"log": str(tmp_path / "cameras.log")},
    )


def _run_geometry(monkeypatch, tmp_path, settings=None):
    from tests.test_annotate import run_stage_script

    run_stage_script(
        monkeypatch,
        "geometry",
        input={"frames": str(tmp_path / "frames.h5"), "dust3r": str(tmp_path / "dust3r.npz")},
        output={"geometry": str(tmp_path / "geometry.h5")},
        params={"settings": settings or {}},
        log={"log": str(tmp_path / "geometry.log")},
    )


def test_geometry_and_cameras_scripts_make_the_dust3r_cameras_from_one_read(scene, tmp_path, monkeypatch):
    """geometry.h5 holds what the cameras stage needs; the cameras script never opens dust3r.npz."""
    from wildsmoke.io import dust3r as io_dust3r
    from wildsmoke.io.geometry import read_geometry
    from wildsmoke.io.h5 import read_attrs, read_h5, write_h5

    d, w, h = scene["npz"], scene["w"], scene["h"]
    n = len(d["poses"])
    np.savez(tmp_path / "dust3r.npz", **d)
    _write_frames(tmp_path, n, h, w)
    write_h5(tmp_path / "masks.h5", {"masks": scene["masks"]}, {"stage": "test"})
    _run_geometry(monkeypatch, tmp_path, {"conf_threshold": 2.0})
    geometry = read_geometry(tmp_path / "geometry.h5")
    assert geometry.depth.shape == (n, h, w) and np.isfinite(geometry.depth).all()
    assert geometry.pts3d.dtype == d["pts3d"].dtype and geometry.conf.dtype == d["conf"].dtype  # stored as read
    assert read_attrs(tmp_path / "geometry.h5")["conf_threshold"] == 2.0

    def no_read(*args):
        raise AssertionError("the cameras stage read dust3r.npz")

    monkeypatch.setattr(io_dust3r, "read_dust3r", no_read)
    _run_cameras(monkeypatch, tmp_path, "dust3r", {"geometry": str(tmp_path / "geometry.h5")})
    direct = run_dust3r(scene)
    c2w, k, depth = read_h5(tmp_path / "cameras.h5", "c2w", "K", "depth")
    (points,) = read_h5(tmp_path / "points.h5", "points")
    np.testing.assert_array_equal(c2w, direct.c2w)
    np.testing.assert_array_equal(k, direct.K)
    np.testing.assert_array_equal(depth, direct.depth)
    np.testing.assert_array_equal(points, direct.points.astype(np.float32))
    assert read_attrs(tmp_path / "cameras.h5")["depth_from"] == "DUSt3R pointmaps"


@pytest.mark.parametrize("name", ["pts3d", "conf"])
def test_geometry_script_refuses_a_broken_dust3r_file_naming_it(tmp_path, monkeypatch, name):
    from tests.test_io import dust3r_arrays

    arrays = dust3r_arrays(n=4, h=8, w=8)
    arrays[name][:] = np.nan
    np.savez(tmp_path / "dust3r.npz", **arrays)
    _write_frames(tmp_path, 4, 32, 32)
    with pytest.raises(ValueError, match=rf"dust3r\.npz: {name} is finite at 0\.0% of its pixels"):
        _run_geometry(monkeypatch, tmp_path)
    assert not (tmp_path / "geometry.h5").exists()


@pytest.mark.parametrize(
    "backend, entry", [("dust3r", "cameras_from_geometry"), ("transforms", "from_transforms"), ("builtin", "builtin")]
)
def test_each_backend_is_passed_exactly_the_settings_it_reads(backend, entry):
    """BACKEND_SETTINGS (what the cameras rule passes) = the ``config.X`` read by the functions of
    wildsmoke/cameras/ that the backend's entry calls, followed by name (``config`` is every function's name for it)."""
    import ast
    import dataclasses
    from pathlib import Path

    import wildsmoke.cameras
    from wildsmoke.cameras.model import BACKEND_SETTINGS, backend_settings

    functions = {}
    for file in Path(wildsmoke.cameras.__file__).parent.glob("*.py"):
        for node in ast.walk(ast.parse(file.read_text())):
            if isinstance(node, ast.FunctionDef):
                functions.setdefault(node.name, []).append(node)
    read, seen, todo = set(), set(), [entry]
    while todo:
        name = todo.pop()
        if name in seen or name not in functions:
            continue
        seen.add(name)
        for node in (n for f in functions[name] for n in ast.walk(f)):
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "config":
                read.add(node.attr)
            elif isinstance(node, ast.Call):
                todo.append(getattr(node.func, "id", getattr(node.func, "attr", None)))
    assert read == BACKEND_SETTINGS[backend]
    fields = {f.name for f in dataclasses.fields(CameraConfig)}
    assert BACKEND_SETTINGS[backend] <= fields
    assert backend_settings(backend, {"backend": "auto", **{k: 0 for k in fields}}).keys() == BACKEND_SETTINGS[backend]


def test_cameras_script_reads_a_transforms_scenes_camera_by_the_videos_file_name(scene, tmp_path, monkeypatch):
    import json

    from wildsmoke.io.h5 import read_attrs, read_h5, write_h5

    w, h = scene["w"], scene["h"]
    angle = 2 * np.arctan(0.5 * w / 60.0)
    entry = {"file_name": "clip.mp4", "camera_angle_x": angle, "transform_matrix": scene["gt"].tolist()}
    (tmp_path / "info.json").write_text(json.dumps({"train_videos": [entry]}))
    _write_frames(tmp_path, len(scene["gt"]), h, w)
    write_h5(tmp_path / "masks.h5", {"masks": scene["masks"]}, {"stage": "test"})
    _run_cameras(monkeypatch, tmp_path, "transforms", {"transforms": str(tmp_path / "info.json")}, "clip.mp4")
    direct = from_transforms(scene["gt"], angle, (w, h), (w, h), scene["masks"])
    (c2w,) = read_h5(tmp_path / "cameras.h5", "c2w")
    np.testing.assert_array_equal(c2w, direct.c2w)
    attrs = read_attrs(tmp_path / "cameras.h5")
    assert attrs["backend"] == "transforms" and "depth_from" not in attrs  # calibrated cameras measure no depth
