"""Every input a stage reads is checked where it is first read, before the stage's costly work:
bad input gives one ValueError naming the file (or key), what is wrong and what was expected.

Video and frame folder, imported masks, the transforms JSON, the SV4D folder, the DehazeFormer
checkpoint and gt.npz (dust3r.npz, the reference mask, the box and the .h5 files are tested
beside their readers).
"""

import json
import math
import re

import cv2
import numpy as np
import pytest
import torch

import wildsmoke.io.png as png_io
import wildsmoke.io.sv4d as sv4d_io
import wildsmoke.io.video as video_io
from tests.conftest import REPO, SHARED_DATA, write_video
from wildsmoke.clean.dehaze.network import dehazeformer_t
from wildsmoke.io.checkpoint import load_dehaze_weights, read_torch_checkpoint
from wildsmoke.io.gt import GT_SHAPES, read_gt
from wildsmoke.io.png import read_mask_folder, write_png
from wildsmoke.io.sv4d import sv4d_clips, sv4d_files
from wildsmoke.io.transforms import RIGID_TOLERANCE, parse_transforms, read_transforms
from wildsmoke.io.video import MIN_FRAME_SIDE_PX, read_frames
from wildsmoke.views.schedule import clips


def no_call(name):
    """A stand-in that fails the test if the costly step it replaces runs."""

    def fail(*args, **kwargs):
        raise AssertionError(f"{name} ran before the input was refused")

    return fail


# --- video file and frame folder -----------------------------------------------------------
def frame_folder(tmp_path, clip, name="frames"):
    folder = tmp_path / name
    folder.mkdir()
    for t, frame in enumerate(clip):
        write_png(folder / f"{t:04d}.png", frame)
    return folder


def test_empty_frame_folder_names_the_other_files(tmp_path):
    folder = tmp_path / "frames"
    folder.mkdir()
    (folder / "notes.txt").write_text("x")
    (folder / "0000.tif").write_bytes(b"II*\x00")
    with pytest.raises(
        ValueError,
        match=r"frames: holds 0 frames \(.png/.jpg/.jpeg\); other files: 0000.tif, notes.txt; "
        r"expected at least frames.total = 2",
    ):
        read_frames(folder, 2)


def test_frame_with_an_image_suffix_but_other_bytes_is_refused_before_decoding(tmp_path, clip, monkeypatch):
    folder = frame_folder(tmp_path, clip)
    (folder / "0007.png").write_bytes(b"GIF89a" + bytes(100))
    monkeypatch.setattr(video_io, "_decode_frame", no_call("decoding"))
    with pytest.raises(ValueError, match=r"0007.png: not a PNG file \(starts with b'GIF89a.*expected b'\\x89PNG"):
        read_frames(folder, 8)
    (folder / "0007.png").write_bytes(b"")
    with pytest.raises(ValueError, match=r"0007.png: empty file \(0 bytes\): expected a PNG frame"):
        read_frames(folder, 8)


def test_truncated_png_frame_names_the_file(tmp_path, clip):
    folder = frame_folder(tmp_path, clip)
    data = (folder / "0003.png").read_bytes()
    (folder / "0003.png").write_bytes(data[:40])
    with pytest.raises(ValueError, match=r"0003.png: cannot decode as a PNG image \(truncated or corrupt\)"):
        read_frames(folder, 8)


def test_frames_of_mixed_sizes_name_the_file_and_both_sizes(tmp_path, clip):
    folder = frame_folder(tmp_path, clip)
    write_png(folder / "0005.png", np.zeros((40, 48, 3), np.uint8))
    with pytest.raises(ValueError, match=r"0005.png: size 48x40 px \(WxH\) differs from the first frame's 48x32 \(0000.png\)"):
        read_frames(folder, 8)


def test_grey_and_16_bit_frames_are_converted(tmp_path, clip):
    grey = clip.mean(axis=-1).astype(np.uint8)
    folder = tmp_path / "grey"
    folder.mkdir()
    for t, frame in enumerate(grey):
        cv2.imwrite(str(folder / f"{t:04d}.png"), frame)
    frames, _ = read_frames(folder, 8)
    assert frames.shape == (8, 32, 48, 3)
    np.testing.assert_array_equal(frames, np.repeat(grey[..., None], 3, axis=-1))
    folder16 = tmp_path / "deep"
    folder16.mkdir()
    for t, frame in enumerate(clip):
        cv2.imwrite(str(folder16 / f"{t:04d}.png"), (frame[..., ::-1].astype(np.uint16) * 257))
    frames, _ = read_frames(folder16, 8)
    assert frames.dtype == np.uint8
    np.testing.assert_array_equal(frames, clip)  # 16-bit v * 257 -> v, not v >> 8 = v - 1 for v >= 128


def test_alpha_frames_opaque_kept_transparent_refused(tmp_path, clip):
    folder = tmp_path / "rgba"
    folder.mkdir()
    for t, frame in enumerate(clip):
        rgba = np.concatenate([frame[..., ::-1], np.full(frame.shape[:2] + (1,), 255, np.uint8)], axis=-1)
        cv2.imwrite(str(folder / f"{t:04d}.png"), rgba)
    frames, _ = read_frames(folder, 8)
    np.testing.assert_array_equal(frames, clip)
    rgba[:8, :12, 3] = 0  # a quarter of the last frame's... first 8x12 block transparent
    cv2.imwrite(str(folder / "0007.png"), rgba)
    with pytest.raises(ValueError, match=r"0007.png: alpha channel with 6.25% of the pixels not opaque: expected opaque frames"):
        read_frames(folder, 8)


def test_empty_video_file_is_named(tmp_path):
    (tmp_path / "video.mp4").write_bytes(b"")
    with pytest.raises(ValueError, match=r"video.mp4: empty file \(0 bytes\): expected a video"):
        read_frames(tmp_path / "video.mp4", 2)


def test_tiny_frames_are_refused_with_the_minimum(tmp_path, clip):
    small = clip[:, :20, :30]
    video = write_video(tmp_path / "small.mp4", np.ascontiguousarray(small))
    with pytest.raises(ValueError, match=rf"small.mp4: frames are 30x20 px \(WxH\): expected at least {MIN_FRAME_SIDE_PX} px"):
        read_frames(video, 4)
    folder = frame_folder(tmp_path, small)
    with pytest.raises(ValueError, match=rf"0000.png: frames are 30x20 px \(WxH\): expected at least {MIN_FRAME_SIDE_PX} px"):
        read_frames(folder, 4)
    read_frames(write_video(tmp_path / "ok.mp4", clip), 4)  # the 32x48 clip is at the minimum


@pytest.mark.parametrize("count", [0, -3, 2.5])
def test_frame_count_below_one_is_refused(tmp_path, clip, count):
    video = write_video(tmp_path / "clip.mp4", clip)
    with pytest.raises(ValueError, match=r"clip.mp4: asked for .* frames: expected frames.total >= 1"):
        read_frames(video, count)


def test_frames_total_is_schema_checked():
    import yaml

    schema = yaml.safe_load((REPO / "schemas" / "config.schema.yaml").read_text())
    text = json.dumps(schema)
    assert '"total": {"type": "integer", "minimum": 2' in text


# --- imported masks ---------------------------------------------------------------------------
def mask_folder(tmp_path, count=3, size=(32, 48)):
    folder = tmp_path / "masks"
    folder.mkdir()
    for t in range(count):
        write_png(folder / f"{t:04d}.png", np.full(size, 255, np.uint8))
    return folder


def test_mask_folder_that_is_a_file_is_named(tmp_path):
    (tmp_path / "masks.png").write_bytes(b"x")
    with pytest.raises(ValueError, match=r"masks.png: a file, not a folder \(expected a folder of mask PNGs"):
        read_mask_folder(tmp_path / "masks.png", 1)


def test_non_png_mask_is_refused_before_any_is_decoded(tmp_path, monkeypatch):
    folder = mask_folder(tmp_path)
    (folder / "0002.png").write_bytes(b"\xff\xd8\xff\xe0 a jpeg")
    monkeypatch.setattr(png_io, "read_mask_png", no_call("decoding"))
    with pytest.raises(ValueError, match=r"0002.png: not a PNG file \(starts with b'\\xff\\xd8"):
        read_mask_folder(folder, 3)


def test_mask_of_a_wrong_size_names_the_file_and_both_sizes(tmp_path, monkeypatch):
    folder = mask_folder(tmp_path)
    write_png(folder / "0001.png", np.zeros((30, 40), np.uint8))
    monkeypatch.setattr(png_io, "read_mask_png", no_call("decoding"))
    with pytest.raises(ValueError, match=r"0001.png: mask is 40x30 px \(WxH\), expected 48x32 like the first mask 0000.png"):
        read_mask_folder(folder, 3)
    with pytest.raises(ValueError, match=r"0000.png: mask is 48x32 px \(WxH\), expected 96x64 or 24x16"):
        read_mask_folder(folder, 1, sizes=((64, 96), (16, 24)))


def test_too_few_masks_name_the_other_files_and_extra_masks_are_allowed(tmp_path):
    folder = mask_folder(tmp_path)
    (folder / "0003.jpg").write_bytes(b"x")
    with pytest.raises(
        ValueError,
        match=r"masks: holds 3 mask PNGs \(other files, not read: 0003.jpg\), expected one a frame, "
        r"frames.total = 4",
    ):
        read_mask_folder(folder, 4)
    masks = read_mask_folder(folder, 2, sizes=((32, 48),))
    assert len(masks) == 2 and masks[0].shape == (32, 48) and masks[0].all()


# --- transforms JSON ----------------------------------------------------------------------
def rotation_y(deg):
    a = math.radians(deg)
    return [[math.cos(a), 0.0, math.sin(a)], [0.0, 1.0, 0.0], [-math.sin(a), 0.0, math.cos(a)]]


def pose(deg=20.0, t=(0.1, 0.2, 3.0)):
    r = rotation_y(deg)
    return [r[0] + [t[0]], r[1] + [t[1]], r[2] + [t[2]], [0.0, 0.0, 0.0, 1.0]]


def info(**changes):
    entry = {"file_name": "video.mp4", "camera_angle_x": 0.7, "camera_hw": [96, 128], "frame_num": 30, "transform_matrix": pose()}
    entry.update(changes)
    entry = {k: v for k, v in entry.items() if v is not None}
    return {
        "train_videos": [{"file_name": "a.mp4", "camera_angle_x": 0.5, "transform_matrix": pose(5)}, entry],
        "test_videos": [{"file_name": "b.mp4", "camera_angle_x": 0.5, "transform_matrix": pose(9)}],
    }


def parse(data, frames=20, source_hw=(96, 128), name="video.mp4"):
    text = data if isinstance(data, str) else json.dumps(data, indent=2)
    return parse_transforms(text, "scene/info.json", name, frames, source_hw)


def test_transforms_good_entry():
    view = parse(info())
    assert view.transform_matrix.shape == (4, 4) and view.camera_angle_x == 0.7 and view.camera_hw == (96, 128)
    per_frame = parse(info(transform_matrix=[pose(t) for t in range(25)]))
    assert per_frame.transform_matrix.shape == (20, 4, 4)  # cut to frames.total


def test_transforms_invalid_json_names_line_and_column():
    text = json.dumps(info(), indent=2).replace('"camera_angle_x": 0.7,', '"camera_angle_x": 0.7,,', 1)
    line = next(i for i, row in enumerate(text.splitlines(), 1) if ",," in row)
    with pytest.raises(ValueError, match=rf"scene/info.json: invalid JSON at line {line}, column \d+: "):
        parse(text)
    with pytest.raises(ValueError, match=r"scene/info.json: empty file"):
        parse("  \n")


@pytest.mark.parametrize("key", ["transform_matrix", "camera_angle_x"])
def test_transforms_missing_key_names_key_and_entry(key):
    with pytest.raises(ValueError, match=rf"info.json: train_videos\[1\] \('video.mp4'\): missing key '{key}'"):
        parse(info(**{key: None}))


def test_transforms_entry_without_file_name_is_named():
    data = info()
    del data["test_videos"][0]["file_name"]
    with pytest.raises(ValueError, match=r"info.json: test_videos\[0\]: missing key 'file_name'"):
        parse(data)


def test_transforms_no_matching_entry_lists_names_found():
    with pytest.raises(
        ValueError,
        match=r"info.json: no entry with file_name 'clip.mov' \(the scene's video\); "
        r"found 3: 'a.mp4', 'video.mp4', 'b.mp4'",
    ):
        parse(info(), name="clip.mov")
    with pytest.raises(ValueError, match=r"info.json: no key 'train_videos' or 'test_videos'"):
        parse({"frames": []})


@pytest.mark.parametrize(
    "matrix, message",
    [
        ([[1, 0, 0], [0, 1, 0], [0, 0, 1]], r"transform_matrix has shape \(3, 3\), expected \(4, 4\)"),
        ([[1, 0], [0, 1, 0, 0]], r"transform_matrix is not a 4x4 list of numbers"),
        ("eye", r"transform_matrix is not a 4x4 list of numbers"),
    ],
)
def test_transforms_matrix_not_4x4(matrix, message):
    with pytest.raises(ValueError, match=r"train_videos\[1\] \('video.mp4'\): " + message):
        parse(info(transform_matrix=matrix))


def test_transforms_matrix_non_finite_or_not_rigid():
    bad = pose()
    bad[0][3] = float("nan")
    with pytest.raises(ValueError, match=r"transform_matrix holds NaN or inf: expected finite"):
        parse(info(transform_matrix=bad))  # json writes NaN, json reads it back
    scaled = [[2.0 * v for v in row[:3]] + row[3:] for row in pose()[:3]] + [pose()[3]]
    with pytest.raises(
        ValueError,
        match=r"transform_matrix is not a rigid transform: rotation part has det 8 .*"
        r"expected det 1 and R\^T R = I within 0.001 \(RIGID_TOLERANCE",
    ):
        parse(info(transform_matrix=scaled))
    mirrored = [[-v for v in pose()[0][:3]] + [0.1]] + pose()[1:]
    with pytest.raises(ValueError, match=r"det -1"):
        parse(info(transform_matrix=mirrored))
    rounded = np.round(np.asarray(pose()), 5)  # float rounding within the tolerance passes
    assert RIGID_TOLERANCE > 1e-5
    parse(info(transform_matrix=rounded.tolist()))
    per_frame = [pose(t) for t in range(20)]
    per_frame[7][3] = [0.0, 0.0, 1.0, 1.0]
    with pytest.raises(ValueError, match=r"transform_matrix \[7\] last row \[0.0, 0.0, 1.0, 1.0\], expected \[0, 0, 0, 1\]"):
        parse(info(transform_matrix=per_frame))


@pytest.mark.parametrize("angle", [0.0, -0.1, math.pi, 4.0, "0.7", True])
def test_transforms_camera_angle_outside_0_pi(angle):
    with pytest.raises(ValueError, match=r"camera_angle_x = .*: expected a number in \(0, pi\) rad"):
        parse(info(camera_angle_x=angle))


def test_transforms_fewer_frames_than_frames_total():
    with pytest.raises(ValueError, match=r"\('video.mp4'\): frame_num = 30: expected at least frames.total = 40"):
        parse(info(), frames=40)
    with pytest.raises(ValueError, match=r"transform_matrix has 12 per-frame matrices, expected at least frames.total = 20"):
        parse(info(transform_matrix=[pose(t) for t in range(12)]))


def test_transforms_camera_hw_aspect_against_the_video():
    with pytest.raises(ValueError, match=r"camera_hw = \[96, 128\] \(HxW, aspect 1.333\) does not match the video's 128x96"):
        parse(info(), source_hw=(128, 96))
    with pytest.raises(ValueError, match=r"camera_hw = \[96\]: expected \[H, W\]"):
        parse(info(camera_hw=[96]))


def test_read_transforms_names_the_file(tmp_path):
    path = tmp_path / "info.json"
    path.write_text('{"train_videos": [\n  {"file_name": "video.mp4",}\n]}')
    with pytest.raises(ValueError, match=rf"{path}: invalid JSON at line 2, column 29: Expecting property name"):
        read_transforms(path, "video.mp4", 10)
    with pytest.raises(ValueError, match=r"nope.json: no such file: expected a transforms JSON"):
        read_transforms(tmp_path / "nope.json", "video.mp4", 10)


@pytest.mark.skipif(not (SHARED_DATA / "scalarflow" / "info.json").exists(), reason="no shared ScalarFlow data")
def test_scalarflow_info_json_passes():
    view = read_transforms(SHARED_DATA / "scalarflow" / "info.json", "train02.mp4", 120, (1920, 1080))
    assert view.camera_hw == (1920, 1080) and 0 < view.camera_angle_x < 1


# --- SV4D folder --------------------------------------------------------------------------------
OFFSETS = (-10.0, 10.0)
CLIPS = clips(25, 21)  # (0, 20), (20, 24)


def sv4d_folder(tmp_path, frames=21, side=32):
    folder = tmp_path / "sv4d"
    folder.mkdir()
    video = np.full((frames, side, side, 3), 200, np.uint8)
    for first, _ in CLIPS:
        for v in (1, 2):
            write_video(folder / f"{first:06d}_v{v:03d}.mp4", video)
    return folder


def test_sv4d_folder_good_and_input_view_allowed(tmp_path):
    folder = sv4d_folder(tmp_path)
    write_video(folder / "000000_v000.mp4", np.zeros((21, 32, 32, 3), np.uint8))  # the input view, not read
    (folder / "README.txt").write_text("sv4d run")
    files = sv4d_files(folder, CLIPS, OFFSETS)
    assert [[p.name for p in files[f]] for f in (0, 20)] == [
        ["000000_v001.mp4", "000000_v002.mp4"],
        ["000020_v001.mp4", "000020_v002.mp4"],
    ]


def test_sv4d_clips_checks_every_file_first_then_decodes_a_clip_by_offset(tmp_path, monkeypatch):
    folder = sv4d_folder(tmp_path)
    clip_videos = sv4d_clips(folder, CLIPS, OFFSETS)
    videos = clip_videos(20, 24)  # the last clip: its first 5 frames of each video
    assert list(videos) == list(OFFSETS)
    for frames in videos.values():
        assert frames.shape == (5, 32, 32, 3) and frames.dtype == np.float32
        assert np.allclose(frames, 200 / 255.0, atol=4 / 255.0)  # mp4v is lossy
    (folder / "000020_v002.mp4").unlink()
    monkeypatch.setattr(sv4d_io, "_probe", no_call("opening a video"))
    with pytest.raises(ValueError, match="missing 1 of 4 SV4D videos"):
        sv4d_clips(folder, CLIPS, OFFSETS)  # before any clip is asked for


def test_sv4d_missing_folder(tmp_path):
    with pytest.raises(ValueError, match=r"sv4d: no such folder, not a folder: expected the folder of SV4D videos"):
        sv4d_files(tmp_path / "sv4d", CLIPS, OFFSETS)


def test_sv4d_missing_file_is_named_before_any_video_is_opened(tmp_path, monkeypatch):
    folder = sv4d_folder(tmp_path)
    (folder / "000020_v002.mp4").unlink()
    monkeypatch.setattr(sv4d_io, "_probe", no_call("opening a video"))
    with pytest.raises(
        ValueError,
        match=r"sv4d: missing 1 of 4 SV4D videos, first 000020_v002.mp4: expected v001..v002 "
        r"\(one per views.offsets = \[-10.0, 10.0\]\) for each clip starting at frame 0, 20 "
        r"\(clips overlap by one frame\); 000020_v002.mp4 is the view at \+10 deg of the clip "
        r"starting at frame 20",
    ):
        sv4d_files(folder, CLIPS, OFFSETS)


def test_sv4d_non_overlapping_clips_are_named(tmp_path, monkeypatch):
    folder = sv4d_folder(tmp_path)
    for v in (1, 2):
        (folder / f"000020_v{v:03d}.mp4").rename(folder / f"000021_v{v:03d}.mp4")
    monkeypatch.setattr(sv4d_io, "_probe", no_call("opening a video"))
    with pytest.raises(ValueError, match=r"missing 2 of 4 .* the folder has clips starting at 0, 21"):
        sv4d_files(folder, CLIPS, OFFSETS)


def test_sv4d_more_views_than_offsets_is_refused(tmp_path, monkeypatch):
    folder = sv4d_folder(tmp_path)
    write_video(folder / "000000_v003.mp4", np.zeros((21, 32, 32, 3), np.uint8))
    monkeypatch.setattr(sv4d_io, "_probe", no_call("opening a video"))
    with pytest.raises(
        ValueError,
        match=r"sv4d: unexpected SV4D videos: 000000_v003.mp4 \(view 3, but views.offsets has 2 "
        r"azimuths \[-10.0, 10.0\]\)",
    ):
        sv4d_files(folder, CLIPS, OFFSETS)
    (folder / "000000_v003.mp4").rename(folder / "000010_v001.mp4")
    with pytest.raises(ValueError, match=r"000010_v001.mp4 \(no clip starts at frame 10; clips start at 0, 20\)"):
        sv4d_files(folder, CLIPS, OFFSETS)


def test_sv4d_undecodable_empty_short_or_non_square_video(tmp_path):
    folder = sv4d_folder(tmp_path)
    path = folder / "000020_v001.mp4"
    path.write_bytes(b"\x00 not a video" * 50)
    with pytest.raises(ValueError, match=r"000020_v001.mp4: (cannot open as a video|no frame could be decoded)"):
        sv4d_files(folder, CLIPS, OFFSETS)
    path.write_bytes(b"")
    with pytest.raises(ValueError, match=r"000020_v001.mp4: empty file \(0 bytes\): expected an SV4D mp4"):
        sv4d_files(folder, CLIPS, OFFSETS)
    write_video(path, np.zeros((3, 32, 32, 3), np.uint8))  # the clip (20, 24) needs 5 frames
    with pytest.raises(ValueError, match=r"000020_v001.mp4: holds 3 frames, expected at least 5"):
        sv4d_files(folder, CLIPS, OFFSETS)
    write_video(path, np.zeros((21, 32, 48, 3), np.uint8))
    with pytest.raises(ValueError, match=r"000020_v001.mp4: frames are 48x32 px \(WxH\): expected square"):
        sv4d_files(folder, CLIPS, OFFSETS)


# --- DehazeFormer checkpoint -------------------------------------------------------------------
@pytest.fixture(scope="module")
def official_state():
    return {"module." + k: v.clone() for k, v in dehazeformer_t(seed=3).state_dict().items()}


def test_checkpoint_not_a_torch_file_or_truncated(tmp_path, official_state):
    path = tmp_path / "dehazeformer-t.pth"
    path.write_bytes(b"<html>404 not found</html>")
    with pytest.raises(ValueError, match=rf"{path}: not a torch checkpoint \(starts with b'<htm', expected a zip archive"):
        read_torch_checkpoint(path)
    path.write_bytes(b"\x80\x02 not a pickle")
    with pytest.raises(ValueError, match=rf"{path}: cannot read as a torch checkpoint .*expected a file written by torch.save"):
        read_torch_checkpoint(path)
    torch.save({"state_dict": official_state}, path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match=rf"{path}: cannot read as a torch checkpoint \(truncated or not a torch file"):
        read_torch_checkpoint(path)
    path.write_bytes(b"")
    with pytest.raises(ValueError, match=rf"{path}: empty file \(0 bytes\)"):
        read_torch_checkpoint(path)


class Opaque:
    pass


def test_checkpoint_with_objects_is_refused_by_weights_only(tmp_path):
    path = tmp_path / "pickled.pth"
    torch.save({"state_dict": {}, "config": Opaque()}, path)
    with pytest.raises(
        ValueError,
        match=rf"{path}: holds a (tests.)?test_inputs.Opaque object, which weights_only loading "
        rf"refuses: expected only tensors",
    ):
        read_torch_checkpoint(path)


def test_checkpoint_wrong_keys_or_shapes_name_key_and_both_shapes(tmp_path, official_state):
    state = dict(official_state)
    state["module.skip1.weight"] = torch.zeros(24, 24, 3, 3)
    path = tmp_path / "dehazeformer-t.pth"
    torch.save({"state_dict": state}, path)
    model = dehazeformer_t(seed=4)
    before = {k: v.clone() for k, v in model.state_dict().items()}
    with pytest.raises(ValueError) as err:
        load_dehaze_weights(model, path)
    message = str(err.value)
    assert message.startswith(f"{path}: checkpoint does not fit DehazeFormer-T")
    assert "skip1.weight: checkpoint (24, 24, 3, 3), expected (24, 24, 1, 1)" in message
    assert "\n" not in message
    assert all(torch.equal(before[k], v) for k, v in model.state_dict().items())  # untouched
    torch.save({"optimizer": {"lr": torch.tensor(0.1)}}, path)
    with pytest.raises(ValueError, match=r"checkpoint entry 'optimizer' is a dict, not a tensor: expected \{'state_dict'"):
        load_dehaze_weights(model, path)
    torch.save({"state_dict": {"conv.weight": torch.zeros(3)}}, path)
    with pytest.raises(ValueError, match=r"missing keys: .* and \d+ more; 1 unexpected keys: conv.weight"):
        load_dehaze_weights(model, path)


def test_checkpoint_non_finite_weights_name_the_tensor(tmp_path, official_state):
    state = dict(official_state)
    bad = state["module.layer1.blocks.0.attn.conv.weight"].clone()
    bad[0, 0, 0, :2] = float("nan")
    state["module.layer1.blocks.0.attn.conv.weight"] = bad
    path = tmp_path / "nan.pth"
    torch.save({"state_dict": state}, path)
    model = dehazeformer_t(seed=4)
    with pytest.raises(
        ValueError,
        match=rf"{path}: checkpoint 1 tensors hold NaN or inf: layer1.blocks.0.attn.conv.weight "
        rf"\(2 of {bad.numel()} values\): expected finite weights",
    ):
        load_dehaze_weights(model, path)
    assert torch.isfinite(model.state_dict()["layer1.blocks.0.attn.conv.weight"]).all()


def test_dehaze_script_loads_the_checkpoint_before_reading_the_frames():
    script = (REPO / "scripts" / "dehaze.py").read_text()
    assert script.index("load_dehaze_weights(model") < script.index("read_h5(snakemake.input.frames")
    assert script.index("load_dehaze_weights(model") < script.index("fine_tune(")


# --- gt.npz -----------------------------------------------------------------------------------
def gt_arrays(t=6, h=8, w=10):
    rng = np.random.default_rng(0)
    return {
        "video": rng.integers(0, 255, (t, h, w, 3), dtype=np.uint8),
        "background": rng.integers(0, 255, (t, h, w, 3), dtype=np.uint8),
        "smoke_input": rng.random((t, h, w), dtype=np.float32),
        "alpha_input": rng.random((t, h, w), dtype=np.float32),
        "smoke_novel": rng.random((t, h, w), dtype=np.float32),
        "alpha_novel": rng.random((t, h, w), dtype=np.float32),
        "K": np.eye(3),
        "c2w": np.repeat(np.eye(4)[None], t, axis=0),
        "density": rng.random((t, 4, 5, 6)).astype(np.float16),
        "grid_lo": np.zeros(3),
        "voxel": np.float64(0.1),
        "sigma_scale": np.float64(9.0),
    }


def save_gt(tmp_path, **changes):
    arrays = gt_arrays()
    arrays.update(changes)
    path = tmp_path / "gt.npz"
    np.savez(path, **{k: v for k, v in arrays.items() if v is not None})
    return path


def test_gt_good_file_cut_to_frames(tmp_path):
    arrays = read_gt(save_gt(tmp_path), tuple(GT_SHAPES), 4)
    assert arrays["smoke_input"].shape == (4, 8, 10) and arrays["K"].shape == (3, 3) and arrays["density"].shape == (4, 4, 5, 6)


@pytest.mark.skipif(not (REPO / "data" / "toy" / "gt.npz").exists(), reason="no toy gt")
def test_toy_gt_passes():
    assert len(read_gt(REPO / "data" / "toy" / "gt.npz", tuple(GT_SHAPES), 32)["video"]) == 32


def test_gt_not_an_npz(tmp_path):
    path = tmp_path / "gt.npz"
    path.write_bytes(b"PK\x03\x04 broken zip" * 10)
    with pytest.raises(ValueError, match=rf"{path}: cannot read as an npz archive .*expected gt.npz written by numpy.savez"):
        read_gt(path, ("smoke_input",))
    np.save(tmp_path / "single.npy", np.zeros(3))
    (tmp_path / "single.npy").rename(path)
    with pytest.raises(ValueError, match=rf"{path}: holds a single array \(3,\), expected an npz archive"):
        read_gt(path, ("smoke_input",))


def test_gt_pickled_array_is_refused(tmp_path):
    path = save_gt(tmp_path, smoke_novel=np.array([{"a": 1}], dtype=object))
    with pytest.raises(ValueError, match=rf"{path}: array smoke_novel cannot be read .*expected a plain numeric array"):
        read_gt(path, ("smoke_input", "smoke_novel"))


def test_gt_missing_array_names_it_and_the_needs(tmp_path):
    path = save_gt(tmp_path, smoke_novel=None)
    with pytest.raises(
        ValueError,
        match=r"gt.npz: missing arrays \['smoke_novel'\]: the ablation needs "
        r"\['smoke_input', 'smoke_novel'\]",
    ):
        read_gt(path, ("smoke_input", "smoke_novel"), 4, "the ablation")


@pytest.mark.parametrize(
    "name, value, message",
    [
        ("smoke_input", np.zeros((6, 8, 10, 3), np.float32), r"smoke_input has shape \(6, 8, 10, 3\), expected \(T, H, W\)"),
        ("c2w", np.zeros((6, 3, 4)), r"c2w has shape \(6, 3, 4\), expected \(T, 4, 4\)"),
        ("voxel", np.array([0.1]), r"voxel has shape \(1,\), expected \(\) \(a scalar\)"),
        ("video", np.zeros((6, 8, 10, 3), np.float32), r"video is float32, expected uint8 RGB"),
        ("alpha_input", np.full((6, 8, 10), 1.5, np.float32), r"alpha_input spans \[1.5, 1.5\], expected values in \[0, 1\]"),
        ("smoke_input", np.full((6, 8, 10), np.nan, np.float32), r"smoke_input holds 480 NaN or inf values, expected finite"),
        ("density", -np.ones((6, 4, 5, 6)), r"density has values down to -1, expected >= 0"),
        ("voxel", np.float64(0.0), r"voxel = 0.0, expected > 0"),
        ("alpha_input", np.zeros((6, 8, 12), np.float32), r"alpha_input has W = 12, expected 10 like video"),
        ("c2w", np.repeat(np.eye(4)[None], 3, axis=0), r"c2w has 3 frames, expected at least frames.total = 4"),
    ],
)
def test_gt_wrong_arrays_are_named(tmp_path, name, value, message):
    path = save_gt(tmp_path, **{name: value})
    with pytest.raises(ValueError, match=rf"{path}: " + message):
        read_gt(path, ("video", "c2w", "alpha_input", "smoke_input", "density", "voxel"), 4)


def test_evaluation_scripts_use_the_one_reader():
    for script in ("evaluate", "evaluate_cameras", "evaluate_extraction", "evaluate_views", "ablation"):
        text = (REPO / "scripts" / f"{script}.py").read_text()
        assert re.search(r"read_gt(_smoke)?\(", text) and "np.load" not in text, script
    evaluate = (REPO / "scripts" / "evaluate.py").read_text()
    assert evaluate.index("read_gt_smoke(") < evaluate.index("render_predictions(")  # before the renders
