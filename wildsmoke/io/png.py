"""PNG images with provenance stored in a ``tEXt`` chunk (keyword ``provenance``)."""

import os
import struct
import zlib
from pathlib import Path

import cv2
import numpy as np

from wildsmoke.io.atomic import atomic_path
from wildsmoke.io.listing import few
from wildsmoke.io.provenance import dumps

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
PROVENANCE_KEY = b"provenance"
IHDR_END = len(PNG_SIGNATURE) + 8 + 13 + 4  # signature, IHDR length+type, IHDR data, CRC


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def to_uint8(image: np.ndarray) -> np.ndarray:
    """Float image in [0, 1] (any NaN as 0) -> uint8, clipped."""
    return (np.clip(np.nan_to_num(image), 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


def write_png(path: str | os.PathLike, image: np.ndarray, provenance: dict | None = None) -> None:
    """Write ``image`` ((H,W) grey or (H,W,3) RGB; uint8, or float in [0,1]) atomically."""
    if image.dtype != np.uint8:
        image = to_uint8(image)
    if image.ndim == 3:
        image = image[..., ::-1]  # RGB -> BGR for OpenCV
    ok, encoded = cv2.imencode(".png", np.ascontiguousarray(image))
    if not ok:
        raise ValueError(f"{path}: could not encode image of shape {image.shape}")
    data = encoded.tobytes()
    if provenance is not None:
        text = _chunk(b"tEXt", PROVENANCE_KEY + b"\x00" + dumps(provenance).encode("latin-1"))
        data = data[:IHDR_END] + text + data[IHDR_END:]
    with atomic_path(path) as tmp:
        Path(tmp).write_bytes(data)


def read_png_text(path: str | os.PathLike) -> dict[str, str]:
    """All ``tEXt`` chunks of a PNG file as {keyword: text}.

    Walks every chunk to IEND, checking each one's CRC: a truncated or corrupt file is a ValueError
    naming it, whichever chunk is damaged.
    """
    data = Path(path).read_bytes()
    if not data.startswith(PNG_SIGNATURE):
        raise ValueError(f"{path}: not a PNG file (no PNG signature)")
    texts, pos, kind = {}, len(PNG_SIGNATURE), b""
    while kind != b"IEND":
        if pos + 12 > len(data):
            raise ValueError(f"{path}: truncated: ends at byte {len(data)} before the IEND chunk")
        (length,) = struct.unpack(">I", data[pos : pos + 4])
        kind, body = data[pos + 4 : pos + 8], data[pos + 8 : pos + 8 + length]
        name = kind.decode("latin-1")
        if pos + 12 + length > len(data):
            raise ValueError(f"{path}: truncated: chunk {name!r} at byte {pos} runs past the end ({len(data)} bytes)")
        (crc,) = struct.unpack(">I", data[pos + 8 + length : pos + 12 + length])
        if crc != zlib.crc32(kind + body):
            raise ValueError(f"{path}: corrupt: chunk {name!r} at byte {pos} fails its CRC")
        if kind == b"tEXt":
            key, _, value = body.partition(b"\x00")
            texts[key.decode("latin-1")] = value.decode("latin-1")
        pos += 12 + length
    return texts


def read_mask_png(path: str | os.PathLike) -> np.ndarray:
    """A mask PNG (any bit depth, grey, palette or colour) -> (H,W) bool, nonzero = True."""
    expected = "expected a PNG mask, nonzero = smoke"
    if not os.path.isfile(path):
        raise ValueError(f"{path}: no such file; {expected}")
    if os.path.getsize(path) == 0:
        raise ValueError(f"{path}: the file is empty (0 bytes); {expected}")
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        with open(path, "rb") as handle:
            png = handle.read(len(PNG_SIGNATURE)) == PNG_SIGNATURE
        what = "a damaged or truncated PNG" if png else "not an image file OpenCV can decode"
        raise ValueError(f"{path}: cannot read as an image ({what}); {expected}")
    if image.ndim == 3:
        image = image[..., :3].max(axis=2)
    return image > 0


def png_size(path: str | os.PathLike) -> tuple[int, int]:
    """(H, W) px of a PNG from its IHDR chunk, without decoding it.

    Raises ValueError naming the file when it is empty, not a PNG or cut short before IHDR.
    """
    with open(path, "rb") as handle:
        head = handle.read(IHDR_END)
    if not head:
        raise ValueError(f"{path}: empty file (0 bytes): expected a PNG")
    if not head.startswith(PNG_SIGNATURE):
        raise ValueError(f"{path}: not a PNG file (starts with {head[:8]!r}, expected {PNG_SIGNATURE!r})")
    if len(head) < IHDR_END or head[12:16] != b"IHDR":
        raise ValueError(f"{path}: truncated PNG ({len(head)} bytes, no IHDR chunk): expected a whole PNG file")
    width, height = struct.unpack(">II", head[16:24])
    return height, width


def read_mask_folder(folder: str | os.PathLike, count: int, sizes: tuple[tuple[int, int], ...] | None = None) -> list[np.ndarray]:
    """The first ``count`` mask PNGs of ``folder`` in name order -> list of (h,w) bool.

    Before any is decoded, every one of them must be a PNG (by its first bytes), all of one
    size, and, where ``sizes`` ((H, W) pairs, e.g. the source and working sizes) is given, of
    one of those sizes. More masks than ``count`` are allowed (the video may be longer than
    frames.total too): the first ``count`` are used. Raises ValueError naming the folder or
    the file, what is wrong and what was expected.
    """
    folder = Path(folder)
    if not folder.is_dir():
        kind = "a file" if folder.exists() else "no such folder"
        raise ValueError(f"{folder}: {kind}, not a folder (expected a folder of mask PNGs, one a frame)")
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() == ".png")
    if len(files) < count:
        others = sorted(p.name for p in folder.iterdir() if p.suffix.lower() != ".png")
        found = f" (other files, not read: {few(others)})" if others else ""
        raise ValueError(f"{folder}: holds {len(files)} mask PNGs{found}, expected one a frame, frames.total = {count}")
    files = files[:count]
    first = png_size(files[0])
    if sizes is not None and first not in [tuple(s) for s in sizes]:
        expected = " or ".join(f"{w}x{h}" for h, w in sizes)
        raise ValueError(
            f"{files[0]}: mask is {first[1]}x{first[0]} px (WxH), expected {expected} (the video's source or working size)"
        )
    for file in files[1:]:
        size = png_size(file)
        if size != first:
            raise ValueError(
                f"{file}: mask is {size[1]}x{size[0]} px (WxH), expected {first[1]}x{first[0]} "
                f"like the first mask {files[0].name}"
            )
    return [read_mask_png(f) for f in files]
