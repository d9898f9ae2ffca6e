import h5py
import numpy as np
import pytest

from tests.conftest import write_video
from wildsmoke.io.atomic import atomic_path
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
    write_h5(path, {"x": data}, provenance, attrs={"fps": 24.0}, dataset_attrs={"x": {"units": "m"}})
    (back,) = read_h5(path, "x")
    np.testing.assert_array_equal(back, data)
    attrs = read_attrs(path)
    assert attrs["fps"] == 24.0
    assert attrs["provenance"]["params"] == {"sigma": 1.5}
    assert attrs["provenance"]["inputs"]["video"]["sha256"] == file_sha256(source)
    with h5py.File(path) as f:
        assert f["x"].attrs["units"] == "m"
    with pytest.raises(KeyError, match="missing dataset"):
        read_h5(path, "y")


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
