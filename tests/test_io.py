import cv2
import h5py
import numpy as np
import pytest

from tests.conftest import write_video
from wildsmoke.io.atomic import atomic_path
from wildsmoke.io.formats import FORMATS
from wildsmoke.io.h5 import read_attrs, read_h5, write_h5
from wildsmoke.io.png import read_mask_folder, read_mask_png, read_png_text, write_png
from wildsmoke.io.provenance import file_sha256, make_provenance
from wildsmoke.io.video import read_frames


def test_atomic_path_keeps_the_old_file_when_the_writer_fails(tmp_path):
    target = tmp_path / "result.txt"
    target.write_text("earlier result")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("killed")
    assert target.read_text() == "earlier result"
    assert list(tmp_path.iterdir()) == [target]


def test_h5_round_trip_with_provenance(tmp_path):
    source = tmp_path / "in.bin"
    source.write_bytes(b"content")
    provenance = make_provenance("stage", {"sigma": 1.5}, {"video": source})
    path = tmp_path / "out.h5"
    data = np.arange(12, dtype=np.float32).reshape(3, 4)
    write_h5(path, {"x": data}, provenance, attrs={"fps": 24.0})
    (back,) = read_h5(path, "x")
    np.testing.assert_array_equal(back, data)
    attrs = read_attrs(path)
    assert attrs["fps"] == 24.0
    assert attrs["provenance"]["params"] == {"sigma": 1.5}
    assert attrs["provenance"]["inputs"]["video"]["sha256"] == file_sha256(source)
    with h5py.File(path) as f:
        assert dict(f["x"].attrs) == {}  # out.h5 is no stage output: nothing declared
    with pytest.raises(ValueError, match="missing dataset"):
        read_h5(path, "y")


def test_a_stage_output_takes_units_and_shape_from_the_formats_module(tmp_path):
    path = tmp_path / "smoke.h5"
    smoke = np.zeros((2, 4, 4), np.float32)
    write_h5(path, {"smoke": smoke, "alpha": smoke}, {"stage": "test"})
    with h5py.File(path) as f:
        assert dict(f["alpha"].attrs) == FORMATS[("smoke.h5", "alpha")].attributes()
        assert f["smoke"].attrs["units"] == "premultiplied grey radiance on black, [0, 1]"
    other = tmp_path / "run1.h5"  # a simulation, named after its scenario
    write_h5(other, {"cfl": np.ones(3)}, {"stage": "test"}, kind="simulation.h5")
    with h5py.File(other) as f:
        assert f["cfl"].attrs["shape"] == "(steps,)"


def test_an_undeclared_dataset_of_a_stage_output_is_refused_before_writing(tmp_path):
    path = tmp_path / "smoke.h5"
    with pytest.raises(ValueError, match=r"\['opacity'\] of smoke.h5 are not declared"):
        write_h5(path, {"smoke": np.zeros(3), "opacity": np.zeros(3)}, {"stage": "test"})
    assert not path.exists()


def test_folder_hash_sees_content_and_names(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "1.png").write_bytes(b"one")
    before = file_sha256(tmp_path / "a")
    (tmp_path / "a" / "1.png").write_bytes(b"two")
    assert file_sha256(tmp_path / "a") != before


def test_png_carries_provenance_and_masks_read_back(tmp_path):
    path = tmp_path / "mask.png"
    mask = np.zeros((10, 12), np.uint8)
    mask[2:5, 3:9] = 255
    write_png(path, mask, {"stage": "annotate"})
    assert '"stage": "annotate"' in read_png_text(path)["provenance"]
    np.testing.assert_array_equal(read_mask_png(path), mask > 0)


def test_read_frames_from_video_and_folder(tmp_path, clip):
    video = write_video(tmp_path / "clip.mp4", clip)
    frames, fps = read_frames(video, 6)
    assert frames.shape == (6, 32, 48, 3) and frames.dtype == np.uint8
    assert fps == pytest.approx(24.0)
    assert np.abs(frames.astype(float) - clip[:6]).mean() < 8  # lossy mp4v
    folder = tmp_path / "frames"
    folder.mkdir()
    for t, frame in enumerate(clip):
        write_png(folder / f"{t:04d}.png", frame)
    frames, fps = read_frames(folder, 8)
    np.testing.assert_array_equal(frames, clip)
    assert fps is None


def test_bad_videos_name_the_file(tmp_path, clip):
    video = write_video(tmp_path / "clip.mp4", clip)
    with pytest.raises(ValueError, match=r"clip.mp4: decoded 8 frames, expected at least frames.total = 9"):
        read_frames(video, 9)
    corrupt = tmp_path / "corrupt.mp4"
    corrupt.write_bytes(b"\x00not a video" * 100)
    with pytest.raises(ValueError, match=r"corrupt.mp4: .*(cannot open|no frame)"):
        read_frames(corrupt, 1)
    with pytest.raises(ValueError, match=r"missing.mp4: no such video"):
        read_frames(tmp_path / "missing.mp4", 1)
    (tmp_path / "clip.txt").write_text("x")
    with pytest.raises(ValueError, match=r"unsupported video type"):
        read_frames(tmp_path / "clip.txt", 1)


def test_mask_folder_errors(tmp_path):
    with pytest.raises(ValueError, match="not a folder"):
        read_mask_folder(tmp_path / "nope", 2)
    (tmp_path / "m").mkdir()
    write_png(tmp_path / "m" / "0.png", np.full((4, 4), 255, np.uint8))
    with pytest.raises(ValueError, match="holds 1 mask PNGs, expected one a frame, frames.total = 2"):
        read_mask_folder(tmp_path / "m", 2)
    (tmp_path / "m" / "1.png").write_bytes(b"garbage")
    with pytest.raises(ValueError, match="1.png: not a PNG file"):
        read_mask_folder(tmp_path / "m", 2)


def test_mask_png_that_is_not_an_image_names_the_file(tmp_path):
    text = tmp_path / "reference_mask.png"
    text.write_text("this is not a png\n")
    with pytest.raises(
        ValueError, match=r"reference_mask\.png: cannot read as an image \(not an image file.*expected a PNG mask"
    ):
        read_mask_png(text)
    damaged = tmp_path / "damaged.png"
    write_png(damaged, np.full((8, 8), 255, np.uint8))
    damaged.write_bytes(damaged.read_bytes()[:20])
    with pytest.raises(ValueError, match=r"damaged\.png: cannot read as an image \(a damaged or truncated PNG\)"):
        read_mask_png(damaged)
    (tmp_path / "empty.png").write_bytes(b"")
    with pytest.raises(ValueError, match=r"empty\.png: the file is empty \(0 bytes\); expected a PNG mask"):
        read_mask_png(tmp_path / "empty.png")
    with pytest.raises(ValueError, match=r"nope\.png: no such file; expected a PNG mask"):
        read_mask_png(tmp_path / "nope.png")


# ---------------------------------------------------------------------------------------------
# dust3r.npz (DESIGN.md): read_dust3r checks the whole file where it is first read
# ---------------------------------------------------------------------------------------------
def dust3r_arrays(n=4, h=6, w=8):
    """A small well-formed dust3r.npz's arrays: n frames, (h,w) pointmaps, conf >= 1."""
    rng = np.random.default_rng(0)
    poses = np.tile(np.eye(4, dtype=np.float32), (n, 1, 1))
    poses[:, :3, 3] = rng.normal(size=(n, 3))
    return {
        "poses": poses,
        "focals": np.full(n, 50.0, np.float32),
        "pp": np.tile([w / 2, h / 2], (n, 1)).astype(np.float32),
        "pts3d": rng.normal(size=(n, h, w, 3)).astype(np.float16),
        "conf": (1.0 + rng.random((n, h, w)) * 5).astype(np.float16),
    }


def save_dust3r(path, **arrays):
    np.savez(path, **arrays)
    return path


def test_read_dust3r_reads_a_good_file_cut_to_the_clip(tmp_path, caplog):
    from wildsmoke.io.dust3r import read_dust3r

    good = dust3r_arrays()
    with caplog.at_level("INFO"):
        arrays = read_dust3r(save_dust3r(tmp_path / "dust3r.npz", **good), 3)
    assert set(arrays) == set(good) and all(len(v) == 3 for v in arrays.values())
    np.testing.assert_array_equal(arrays["pts3d"], good["pts3d"][:3])
    assert arrays.valid_fraction == 1.0 and arrays.finite == {"pts3d": 1.0, "conf": 1.0}
    assert "every pixel finite" in caplog.text


def test_read_dust3r_refuses_files_that_are_not_npz_archives(tmp_path):
    from wildsmoke.io.dust3r import read_dust3r

    text = tmp_path / "text" / "dust3r.npz"
    text.parent.mkdir()
    text.write_text("poses focals pp pts3d conf\n")
    with pytest.raises(
        ValueError,
        match=r"text/dust3r\.npz: not an \.npz archive \(not a zip archive, or truncated; "
        r"\d+ bytes\); expected DUSt3R's export, an \.npz archive of poses, focals",
    ):
        read_dust3r(text, 4)
    empty = tmp_path / "empty.npz"
    empty.write_bytes(b"")
    with pytest.raises(ValueError, match=r"empty\.npz: not an \.npz archive \(the file is empty, 0 bytes\)"):
        read_dust3r(empty, 4)
    whole = save_dust3r(tmp_path / "whole.npz", **dust3r_arrays()).read_bytes()
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(whole[: len(whole) // 2])
    with pytest.raises(ValueError, match=r"truncated\.npz: not an \.npz archive \(not a zip archive, or truncated"):
        read_dust3r(truncated, 4)
    npy = tmp_path / "poses.npz"
    with open(npy, "wb") as handle:
        np.save(handle, dust3r_arrays()["poses"])
    with pytest.raises(ValueError, match=r"poses\.npz: not an \.npz archive \(an \.npy array, not an archive"):
        read_dust3r(npy, 4)
    with pytest.raises(ValueError, match=r"nope\.npz: no such file; expected DUSt3R's export"):
        read_dust3r(tmp_path / "nope.npz", 4)


def test_read_dust3r_refuses_pickles_and_non_numeric_arrays(tmp_path):
    from wildsmoke.io.dust3r import read_dust3r

    arrays = dust3r_arrays()
    pickled = dict(arrays, focals=np.array([50.0, "x", None, 1], dtype=object))
    with pytest.raises(
        ValueError,
        match=r"pickled\.npz: array focals holds Python objects \(pickled data, not read\); "
        r"expected a numeric array",
    ):
        read_dust3r(save_dust3r(tmp_path / "pickled.npz", **pickled), 4)
    text = dict(arrays, pp=np.array([["a", "b"]] * 4))
    with pytest.raises(ValueError, match=r"text\.npz: pp has dtype <U1; expected a real numeric array"):
        read_dust3r(save_dust3r(tmp_path / "text.npz", **text), 4)
    missing = {k: v for k, v in arrays.items() if k != "conf"}
    with pytest.raises(
        ValueError,
        match=r"missing\.npz: missing arrays \['conf'\]; expected \['poses', 'focals', "
        r"'pp', 'pts3d', 'conf'\].*has \['focals', 'poses', 'pp', 'pts3d'\]",
    ):
        read_dust3r(save_dust3r(tmp_path / "missing.npz", **missing), 4)


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda a: a.update(poses=a["poses"][:, :3]), r"poses has shape \(4, 3, 4\); expected \(N,4,4\)"),
        (lambda a: a.update(focals=np.full((4, 2), 50.0)), r"focals has shape \(4, 2\); expected \(4,\) or \(4,1\)"),
        (lambda a: a.update(pp=a["pp"][:3]), r"pp has shape \(3, 2\); expected \(4,2\)"),
        (lambda a: a.update(pts3d=a["pts3d"][..., 0]), r"pts3d has shape \(4, 6, 8\); expected \(N,H,W,3\) = \(4,H,W,3\)"),
        (lambda a: a.update(conf=a["conf"][:, :, :5]), r"conf has shape \(4, 6, 5\); expected \(4,6,8\) like pts3d"),
        (
            lambda a: a["poses"].__setitem__((2, 0, 3), np.nan),
            r"poses has 1 NaN or inf values \(first in frame 2\); "
            r"expected finite camera-to-world",
        ),
        (lambda a: a["focals"].__setitem__(1, 0.0), r"focals\[1\] = 0; expected focal lengths > 0 px"),
        (lambda a: a["pp"].__setitem__((3, 1), np.inf), r"pp has 1 NaN or inf values \(first in frame 3\)"),
        (
            lambda a: a["conf"].__setitem__((0, 0, 0), 0.5),
            r"conf has 1 values below 1 \(min 0\.5\); expected DUSt3R's raw "
            r"confidence scene\.im_conf \(>= 1\)",
        ),
    ],
)
def test_read_dust3r_checks_shapes_cameras_and_conf(tmp_path, edit, message):
    from wildsmoke.io.dust3r import read_dust3r

    arrays = dust3r_arrays()
    edit(arrays)
    path = save_dust3r(tmp_path / "dust3r.npz", **arrays)
    with pytest.raises(ValueError, match=r"dust3r\.npz: " + message):
        read_dust3r(path, 4)


def test_read_dust3r_needs_the_clips_frames(tmp_path):
    from wildsmoke.io.dust3r import read_dust3r

    path = save_dust3r(tmp_path / "dust3r.npz", **dust3r_arrays())
    with pytest.raises(ValueError, match=r"dust3r\.npz: poses has 4 frames, expected at least frames\.total = 5"):
        read_dust3r(path, 5)
    # a NaN beyond the clip's frames is not the clip's concern
    arrays = dust3r_arrays()
    arrays["poses"][3] = np.nan
    assert read_dust3r(save_dust3r(tmp_path / "longer.npz", **arrays), 3).valid_fraction == 1.0


@pytest.mark.parametrize("name", ["pts3d", "conf"])
def test_read_dust3r_refuses_mostly_non_finite_pointmaps(tmp_path, name):
    from wildsmoke.io.dust3r import DUST3R_MIN_FINITE_FRACTION, read_dust3r

    arrays = dust3r_arrays()
    arrays[name][:] = np.nan
    path = save_dust3r(tmp_path / "dust3r.npz", **arrays)
    with pytest.raises(
        ValueError,
        match=rf"dust3r\.npz: {name} is finite at 0\.0% of its pixels \(frames 0-3\); "
        rf"expected at least 50% \(DUSt3R gives every pixel",
    ):
        read_dust3r(path, 4)
    assert DUST3R_MIN_FINITE_FRACTION == 0.5
    arrays = dust3r_arrays(n=5)
    arrays[name][:3] = np.inf  # 3 of 5 frames: 40% finite
    with pytest.raises(ValueError, match=rf"most\.npz: {name} is finite at 40\.0% of its pixels \(frames 0-4\)"):
        read_dust3r(save_dust3r(tmp_path / "most.npz", **arrays), 5)


def test_read_dust3r_drops_the_invalid_pixels_of_a_partly_invalid_file(tmp_path, caplog):
    from wildsmoke.io.dust3r import read_dust3r

    arrays = dust3r_arrays(n=4, h=10, w=10)
    bad_pts = np.zeros((4, 10, 10), bool)
    bad_pts[:, :2] = True  # 20% of the points
    bad_conf = np.zeros((4, 10, 10), bool)
    bad_conf[:, 1:3] = True  # 20% of the confidences, half of them where the point is bad too
    arrays["pts3d"][bad_pts, 1] = np.nan
    arrays["conf"][bad_conf] = np.inf
    with caplog.at_level("INFO"):
        out = read_dust3r(save_dust3r(tmp_path / "dust3r.npz", **arrays), 4)
    assert out.finite == {"pts3d": pytest.approx(0.8), "conf": pytest.approx(0.8)}
    assert out.valid_fraction == pytest.approx(0.7)
    invalid = bad_pts | bad_conf
    assert np.isnan(out["pts3d"][invalid]).all() and np.isfinite(out["pts3d"][~invalid]).all()
    assert np.all(out["conf"][invalid] == 1.0) and np.isfinite(out["conf"]).all()
    np.testing.assert_array_equal(out["conf"][~invalid], arrays["conf"][~invalid])
    assert out["pts3d"].dtype == np.float16 and out["conf"].dtype == np.float16
    assert "dust3r.npz: pts3d finite at 80.0%, conf at 80.0% of the pixels: using the 70.0%" in caplog.text


@pytest.mark.parametrize(
    "name, dataset, data, message",
    [
        ("smoke.h5", "alpha", np.full((2, 4, 4), 1.7, np.float32), "dataset alpha has values up to 1.7, expected at most 1"),
        ("frames.h5", "frames", np.zeros((2, 4, 4), np.float32), r"dataset frames has shape \(2, 4, 4\), expected \(T,H,W,3\)"),
        ("frames.h5", "frames", np.full((2, 4, 4, 3), np.nan, np.float32), "dataset frames holds 96 NaN or infinite values"),
        ("cameras.h5", "c2w", np.zeros((2, 3, 4)), r"dataset c2w has shape \(2, 3, 4\), expected \(T,4,4\)"),
        ("views.h5", "weights", -np.ones((2, 6), np.float32), "dataset weights has values down to -1, expected at least 0"),
    ],
)
def test_a_result_holding_the_wrong_thing_names_the_file_and_dataset(tmp_path, name, dataset, data, message):
    path = tmp_path / name
    write_h5(path, {dataset: data}, {"stage": "test"})
    with pytest.raises(ValueError, match=f"{path}: {message}.*rebuild it"):
        read_h5(path, dataset)


def test_results_are_read_when_they_fit_their_format(tmp_path):
    depth = np.ones((2, 4, 4), np.float32)
    depth[0, 0, 0] = np.nan  # cameras.h5's depth is NaN where DUSt3R was not confident
    write_h5(tmp_path / "cameras.h5", {"depth": depth}, {"stage": "test"})
    write_h5(tmp_path / "other.h5", {"alpha": np.full((2, 4, 4), 5.0, np.float32)}, {"stage": "test"})
    assert np.isnan(read_h5(tmp_path / "cameras.h5", "depth")[0]).sum() == 1
    assert read_h5(tmp_path / "other.h5", "alpha")[0].max() == 5.0  # a file name without a format is read as it is


def test_measurement_origin_names_the_commit_or_says_unknown(tmp_path):
    import subprocess

    from tests.conftest import REPO
    from wildsmoke.io.provenance import measurement_origin

    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True, text=True).stdout.strip()
    origin = measurement_origin(REPO)
    assert origin["commit"] == (head or "unknown") and "cores" in origin["machine"] and origin["date"].endswith("UTC")
    assert measurement_origin(tmp_path)["commit"] == "unknown"  # not a git checkout


def test_geometry_h5_round_trips_and_is_checked_against_its_format(tmp_path):
    """geometry.h5 (the geometry stage): every dataset declared, read back as written, a broken one named."""
    import h5py

    from wildsmoke.cameras.pointmaps import dust3r_geometry
    from wildsmoke.io.formats import dataset_format
    from wildsmoke.io.geometry import GEOMETRY_DATASETS, read_geometry, read_geometry_depth, write_geometry

    geometry = dust3r_geometry(**dust3r_arrays(n=3, h=6, w=8), working_size=(16, 12))
    path = tmp_path / "geometry.h5"
    write_geometry(path, geometry, {"stage": "test"})
    back = read_geometry(path)
    for name in GEOMETRY_DATASETS:
        assert dataset_format(path, name) is not None, name
        np.testing.assert_array_equal(getattr(back, name), getattr(geometry, name), err_msg=name)
        assert getattr(back, name).dtype == getattr(geometry, name).dtype, name
    assert (back.width, back.height, back.conf_threshold, back.notes) == (16, 12, 2.0, geometry.notes)
    assert back.depth.shape == (3, 12, 16) and back.K.shape == (3, 3, 3)
    for got, want in zip(read_geometry_depth(path), (geometry.c2w, geometry.K, geometry.depth)):
        np.testing.assert_array_equal(got, want)
    with h5py.File(path, "a") as f:
        f["conf"][0, 0, 0] = 0.5  # not DUSt3R's raw confidence
    with pytest.raises(ValueError, match=r"geometry\.h5: dataset conf has values down to 0\.5, expected at least 1"):
        read_geometry(path)


@pytest.mark.parametrize("kind", ["video", "folder"])
def test_read_clip_is_read_frames_brought_to_the_working_size(tmp_path, kind):
    from wildsmoke.core.imaging import resize_stack, working_size
    from wildsmoke.io.video import read_clip

    rng = np.random.default_rng(1)
    clip = (rng.random((5, 60, 90, 3)) * 255).astype(np.uint8)
    if kind == "video":
        source = tmp_path / "clip.avi"
        writer = cv2.VideoWriter(str(source), cv2.VideoWriter_fourcc(*"MJPG"), 12.0, (90, 60))
        for frame in clip:
            writer.write(frame[..., ::-1])
        writer.release()
    else:
        source = tmp_path / "frames"
        source.mkdir()
        for t, frame in enumerate(clip):
            cv2.imwrite(str(source / f"{t:03d}.png"), frame[..., ::-1])
    raw, fps = read_frames(source, 4)
    read = read_clip(source, 4, max_size=45)
    assert read.source_size == (60, 90) and read.fps == fps and read.frames.dtype == np.float32
    np.testing.assert_array_equal(read.frames, resize_stack(raw, working_size(60, 90, 45)).astype(np.float32) / 255.0)
    with pytest.raises(ValueError, match="expected at least frames.total = 9"):
        read_clip(source, 9, max_size=45)
