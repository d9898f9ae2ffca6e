"""OpenVDB sequences of the asset grids: a writer and an independent reader, both pure numpy.

``write_vdb_sequence`` writes file format 224 (OpenVDB 10) with zip and active-mask compression:
float and vec3s trees of the standard 5-4-3 layout, no tiles, background zero. ``read_vdb`` (plus
python-blosc for Blosc-compressed files) reads what OpenVDB 10 writes: file format 222-224, float
and vec3s trees of the 5-4-3 layout, half floats, tiles, every per-node compression.
"""

import math
import os
import struct
import uuid
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from wildsmoke.io.atomic import atomic_path

GRID_METADATA = {  # stored on every grid beside the transform
    "density": {"units": "sum of o_i phi_i(x) over visual particles (opacity units)", "up_axis": "y"},
    "vel": {"units": "world units per second, components (x, y, z)", "up_axis": "y"},
}

VDB_MAGIC = 0x56444220  # " BDV" as a little-endian int64
FILE_VERSIONS = range(222, 225)  # 222: per-grid compression and per-node mask bytes; 224: what OpenVDB 10 writes
UUID_CHARS = 36
UNIQUE_NAME_SEPARATOR = "\x1e"  # a grid's unique name is its name, then this and a count for duplicates
HALF_SUFFIX = "_HalfFloat"  # grid type suffix: values stored as 16-bit floats
TREE_TYPES = {"Tree_float_5_4_3": ("float", ()), "Tree_vec3s_5_4_3": ("vec3s", (3,))}
NODE_LOG2 = (5, 4, 3)  # log2 of the edge, in children, of the two internal node levels and the leaf
LEAF_SIZE = 1 << 3 * NODE_LOG2[-1]  # voxels in a leaf, 8^3
MAX_DENSE_VOXELS = 1 << 28  # active bounding boxes larger than this are refused (1 GiB of float32)
COMPRESS_ZIP, COMPRESS_ACTIVE_MASK, COMPRESS_BLOSC = 0x1, 0x2, 0x4
(
    NO_MASK_OR_INACTIVE_VALS,
    NO_MASK_AND_MINUS_BG,
    NO_MASK_AND_ONE_INACTIVE_VAL,
    MASK_AND_NO_INACTIVE_VALS,
    MASK_AND_ONE_INACTIVE_VAL,
    MASK_AND_TWO_INACTIVE_VALS,
    NO_MASK_AND_ALL_VALS,
) = range(7)  # per-node byte
META_FORMATS = {
    "bool": "<?",
    "int32": "<i",
    "int64": "<q",
    "float": "<f",
    "double": "<d",
    "vec3i": "<3i",
    "vec3s": "<3f",
    "vec3d": "<3d",
}  # other metadata types are kept as bytes


def write_vdb_sequence(
    folder: str | os.PathLike,
    density: np.ndarray,
    velocity: np.ndarray,
    origin: np.ndarray,
    voxel_size: float,
) -> list[Path]:
    """Write ``folder/density.0001.vdb``, ``density.0002.vdb``, ... (one a frame) and return their paths.

    ``density`` (S,X,Y,Z) and ``velocity`` (S,X,Y,Z,3) on the asset grid: array axes (X, Y, Z) are
    world x, y, z, world y up; ``origin`` (3,) is the corner of cell 0 and ``voxel_size`` the cell
    edge, world units. Each file holds the FloatGrid ``density`` and the Vec3SGrid ``vel``
    (contravariant relative), whose transforms put voxel (i,j,k)'s centre at
    ``origin + (i+0.5, j+0.5, k+0.5) * voxel_size``; zero voxels (density 0, velocity (0,0,0)) are
    inactive. Each file is written atomically (a temporary beside it, then renamed).
    """
    density, velocity = np.asarray(density, np.float32), np.asarray(velocity, np.float32)
    origin, voxel_size = np.asarray(origin, np.float64), float(voxel_size)
    if density.ndim != 4 or 0 in density.shape:
        raise ValueError(f"density: expected (S, X, Y, Z) with every size > 0, got shape {density.shape}")
    if velocity.shape != density.shape + (3,):
        raise ValueError(f"velocity: expected shape {density.shape + (3,)} to match density, got {velocity.shape}")
    if origin.shape != (3,) or not np.isfinite(origin).all():
        raise ValueError(f"origin: expected 3 finite numbers, got {origin.tolist()}")
    if not (np.isfinite(voxel_size) and voxel_size > 0):
        raise ValueError(f"voxel_size: expected a finite number > 0, got {voxel_size}")
    for name, values in (("density", density), ("velocity", velocity)):
        if not np.isfinite(values).all():
            raise ValueError(f"{name}: holds NaN or Inf")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    translation = origin + 0.5 * voxel_size
    paths = [folder / f"density.{t + 1:04d}.vdb" for t in range(len(density))]
    for path, frame_density, frame_velocity in zip(paths, density, velocity):
        grids = [
            ("density", "Tree_float_5_4_3", frame_density, {"class": "fog volume"}),
            ("vel", "Tree_vec3s_5_4_3", frame_velocity, {"class": "unknown", "vector_type": "contravariant relative"}),
        ]
        with atomic_path(path) as tmp:
            Path(tmp).write_bytes(_vdb_file(grids, voxel_size, translation))
    return paths


FILE_VERSION_WRITTEN, LIBRARY_VERSION_WRITTEN = 224, (10, 0)  # what OpenVDB 10 writes
COMPRESSION_WRITTEN = COMPRESS_ZIP | COMPRESS_ACTIVE_MASK  # every reader has zlib; Blosc is optional in OpenVDB


def _vdb_file(grids: list, voxel_size: float, translation: np.ndarray) -> bytes:
    """The bytes of a .vdb file holding ``grids`` [(name, tree type, values (X,Y,Z[,3]), metadata {key: text})],
    all on the map index -> world = index * voxel_size + translation (a UniformScaleTranslateMap)."""
    out = bytearray(struct.pack("<qIIIB", VDB_MAGIC, FILE_VERSION_WRITTEN, *LIBRARY_VERSION_WRITTEN, 1))
    out += str(uuid.uuid4()).upper().encode()  # UUID_CHARS
    out += _metamap({})  # file-level metadata
    out += struct.pack("<i", len(grids))
    for name, tree_type, values, metadata in grids:
        out += _string(name) + _string(tree_type) + _string("")  # unique name, type, instance parent
        positions = len(out)
        out += bytes(24)  # grid, block and end positions, filled in below
        grid_pos = len(out)
        on = values != 0 if values.ndim == 3 else np.any(values != 0, axis=-1)
        topology, buffers, bbox = _tree(values, on)
        meta = {"name": name, **metadata, **GRID_METADATA[name], "is_saved_as_half_float": False}
        if bbox is not None:
            meta |= {"file_bbox_min": bbox[0], "file_bbox_max": bbox[1]}
        meta["file_voxel_count"] = int(on.sum())
        out += struct.pack("<I", COMPRESSION_WRITTEN) + _metamap(meta) + _transform(voxel_size, translation) + topology
        block_pos = len(out)
        out += buffers
        out[positions : positions + 24] = struct.pack("<qqq", grid_pos, block_pos, len(out))
    return bytes(out)


def _string(text: str) -> bytes:
    raw = text.encode()
    return struct.pack("<I", len(raw)) + raw


def _metamap(meta: dict) -> bytes:
    """A MetaMap: strings, bools, int64s and (lo, hi) int triples as vec3i."""
    out = bytearray(struct.pack("<I", len(meta)))
    for key, value in meta.items():
        if isinstance(value, str):
            kind, raw = "string", value.encode()
        elif isinstance(value, bool):
            kind, raw = "bool", struct.pack(META_FORMATS["bool"], value)
        elif isinstance(value, int):
            kind, raw = "int64", struct.pack(META_FORMATS["int64"], value)
        else:
            kind, raw = "vec3i", struct.pack(META_FORMATS["vec3i"], *(int(v) for v in value))
        out += _string(key) + _string(kind) + struct.pack("<I", len(raw)) + raw
    return bytes(out)


def _transform(voxel_size: float, translation: np.ndarray) -> bytes:
    """A UniformScaleTranslateMap: translation, scale, voxel size, 1/scale, 1/scale^2, 1/(2 scale) (voxel_size > 0)."""
    scale = np.full(3, voxel_size)
    fields = [translation, scale, scale, 1.0 / scale, 1.0 / scale**2, 0.5 / scale]
    return _string("UniformScaleTranslateMap") + np.asarray(fields, "<f8").tobytes()


def _mask(bits: np.ndarray) -> bytes:
    """A NodeMask: (size,) bool as little-endian 64-bit words (the inverse of ``_Stream.mask``)."""
    return np.packbits(bits, bitorder="little").tobytes()


def _node_values(values: np.ndarray) -> bytes:
    """A node's stored values under COMPRESSION_WRITTEN: every inactive value is the background (zero), so the
    per-node byte says so and only the active ``values`` (n,) or (n,3) follow, as a zip block."""
    raw = np.ascontiguousarray(values, "<f4").tobytes()
    zipped = zlib.compress(raw)
    block = struct.pack("<q", len(zipped)) + zipped if len(zipped) < len(raw) else struct.pack("<q", -len(raw)) + raw
    return struct.pack("<b", NO_MASK_OR_INACTIVE_VALS) + block


def _tree(values: np.ndarray, on: np.ndarray) -> tuple[bytes, bytes, tuple | None]:
    """(topology, leaf buffers, active index bbox (lo, hi) or None) of a background-zero 5-4-3 tree holding
    the voxels ``on`` (X,Y,Z) of ``values`` (X,Y,Z[,3]), voxel (i,j,k) at array index (i,j,k); no tiles."""
    leaf_edge = 1 << NODE_LOG2[-1]
    channels = values.shape[3:]
    background = np.zeros(channels, "<f4").tobytes()
    padded = [-n % leaf_edge for n in on.shape]
    on = np.pad(on, [(0, p) for p in padded])
    values = np.pad(values, [(0, p) for p in padded] + [(0, 0)] * len(channels))
    blocks = tuple(n // leaf_edge for n in on.shape)
    leaf_on = on.reshape(blocks[0], leaf_edge, blocks[1], leaf_edge, blocks[2], leaf_edge).transpose(0, 2, 4, 1, 3, 5)
    leaf_values = values.reshape(blocks[0], leaf_edge, blocks[1], leaf_edge, blocks[2], leaf_edge, *channels).transpose(
        0, 2, 4, 1, 3, 5, *range(6, 6 + len(channels))
    )
    leaves = np.argwhere(leaf_on.reshape(*blocks, -1).any(-1))  # (L,3) leaf indices, x-major order
    if not len(leaves):
        return struct.pack("<i", 1) + background + struct.pack("<II", 0, 0), b"", None
    # every voxel index: root child (edge 4096) > internal child (edge 128) > leaf (edge 8) > voxel, x-major
    per_lower = 1 << NODE_LOG2[1]  # leaves along an edge of a lower internal node
    per_upper = 1 << NODE_LOG2[0]  # lower nodes along an edge of an upper internal node
    lower_of = leaves // per_lower
    upper_of = lower_of // per_upper
    topology = bytearray(struct.pack("<i", 1) + background)
    uppers = np.unique(upper_of, axis=0)  # sorted lexicographically, as the root's map of children
    topology += struct.pack("<II", 0, len(uppers))
    buffers = bytearray()
    for upper in uppers:
        in_upper = np.all(upper_of == upper, axis=1)
        lowers = np.unique(lower_of[in_upper], axis=0)
        topology += np.asarray(upper * per_upper * per_lower * leaf_edge, "<i4").tobytes()
        topology += _internal_topology(lowers - upper * per_upper, NODE_LOG2[0], channels)
        for lower in lowers:  # the upper node's children in offset (x-major) order: np.unique sorts so
            in_lower = np.all(lower_of == lower, axis=1)
            children = leaves[in_lower]
            topology += _internal_topology(children - lower * per_lower, NODE_LOG2[1], channels)
            for leaf in children:
                leaf_mask = leaf_on[tuple(leaf)].reshape(-1)
                topology += _mask(leaf_mask)
                buffers += _mask(leaf_mask) + _node_values(leaf_values[tuple(leaf)].reshape(-1, *channels)[leaf_mask])
    active = np.argwhere(on)
    return bytes(topology), bytes(buffers), (active.min(0).tolist(), active.max(0).tolist())


def _internal_topology(children: np.ndarray, log2: int, channels: tuple) -> bytes:
    """An internal node's child mask, value mask (no active tile) and values (none active) for ``children``
    (C,3) child coordinates within the node, each in [0, 2**log2)."""
    size = 1 << 3 * log2
    child_mask = np.zeros(size, bool)
    child_mask[(children[:, 0] << 2 * log2) | (children[:, 1] << log2) | children[:, 2]] = True
    return _mask(child_mask) + _mask(np.zeros(size, bool)) + _node_values(np.zeros((0, *channels), np.float32))


VERIFY_TOLERANCE = 1e-6  # float32 values go through the file unchanged; this allows rounding of the transform only


def verify_vdb_file(
    path: str | os.PathLike, density: np.ndarray, velocity: np.ndarray, origin: np.ndarray, voxel_size: float
) -> dict:
    """Read ``path`` back with :func:`read_vdb` (not libopenvdb) and compare it with what was written.

    Checks the grid names ``density`` and ``vel``, the voxel size, the translation (voxel (0,0,0)'s
    centre at ``origin + 0.5 voxel``) and every value on the (X,Y,Z) grid. Returns the largest
    differences; raises ValueError naming the file and the check that failed.
    """
    grids = read_vdb(path)
    if set(grids) != {"density", "vel"}:
        raise ValueError(f"{path}: grids {sorted(grids)}, expected ['density', 'vel']")
    report = {}
    for name, expected in (("density", np.asarray(density, np.float32)), ("vel", np.asarray(velocity, np.float32))):
        grid = grids[name]
        translation = np.asarray(origin, np.float64) + 0.5 * voxel_size
        geometry = max(float(np.abs(grid.voxel_size - voxel_size).max()), float(np.abs(grid.translation - translation).max()))
        dense = np.zeros_like(expected)
        if grid.values.size:
            lo = grid.index_min
            hi = lo + np.array(grid.values.shape[:3])
            if (lo < 0).any() or (hi > np.array(expected.shape[:3])).any():
                raise ValueError(
                    f"{path}: grid {name} has active voxels {lo.tolist()}..{hi.tolist()} outside {expected.shape[:3]}"
                )
            dense[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]] = np.where(
                grid.active.reshape(grid.active.shape + (1,) * (expected.ndim - 3)), grid.values, 0.0
            )
        value_error = float(np.abs(dense - expected).max()) if expected.size else 0.0
        if geometry > VERIFY_TOLERANCE * max(1.0, abs(voxel_size)) or value_error > VERIFY_TOLERANCE:
            raise ValueError(f"{path}: grid {name} read back differs: transform by {geometry:.3g}, values by {value_error:.3g}")
        report[name] = {
            "transform_error": geometry,
            "value_error": value_error,
            "active_voxels": int(grid.active.sum()) if grid.values.size else 0,
        }
    return report


def verify_vdb_sequence(
    paths: list[Path],
    density: np.ndarray,
    velocity: np.ndarray,
    origin: np.ndarray,
    voxel_size: float,
    on_file: Callable[[int], object] | None = None,
) -> dict:
    """:func:`verify_vdb_file` on each of ``paths`` (frame t of ``density`` (S,X,Y,Z), ``velocity`` (S,X,Y,Z,3))
    -> the export report's entry: files, first, voxel_size, origin, the largest value error of each grid.
    ``on_file(1)`` is called after each file."""
    worst = {"density": 0.0, "vel": 0.0}
    for t, path in enumerate(paths):
        checked = verify_vdb_file(path, density[t], velocity[t], origin, voxel_size)
        for grid in worst:
            worst[grid] = max(worst[grid], checked[grid]["value_error"])
        if on_file is not None:
            on_file(1)
    return {
        "files": len(paths),
        "first": str(paths[0]),
        "voxel_size": voxel_size,
        "origin": np.asarray(origin).tolist(),
        "max_value_error": worst,
    }


@dataclass(frozen=True)
class VdbGrid:
    """One grid of a .vdb file, dense over the bounding box of its active voxels.

    ``values[a, b, c]`` is voxel ``index_min + (a, b, c)``, whose centre is at world
    ``translation + index * voxel_size``; shape (X,Y,Z) for float grids, (X,Y,Z,3) for vec3s, all
    sizes 0 for a grid with no active voxel. Inactive voxels hold ``background``.
    """

    name: str
    value_type: str  # "float" or "vec3s"
    voxel_size: np.ndarray  # (3,) world units
    translation: np.ndarray  # (3,) world position of voxel (0,0,0)
    index_min: np.ndarray  # (3,) int64
    values: np.ndarray  # float32 (X,Y,Z) or (X,Y,Z,3)
    active: np.ndarray  # bool (X,Y,Z)
    background: np.ndarray  # float32 () or (3,)
    metadata: dict


class _Stream:
    """A read position in the bytes of ``path``; running off either end, or text that is not UTF-8, is a
    ValueError naming the file."""

    def __init__(self, path):
        self.path, self.data, self.pos = path, Path(path).read_bytes(), 0

    def error(self, what: str) -> ValueError:
        return ValueError(f"{self.path}: {what}")

    def take(self, count: int) -> bytes:
        if count < 0 or self.pos < 0 or self.pos + count > len(self.data):
            raise self.error(f"truncated: {count} bytes wanted at offset {self.pos} of {len(self.data)}")
        self.pos += count
        return self.data[self.pos - count : self.pos]

    def unpack(self, fmt: str):
        values = struct.unpack(fmt, self.take(struct.calcsize(fmt)))
        return values[0] if len(values) == 1 else values

    def string(self) -> str:
        return self.text(self.take(self.unpack("<I")))

    def text(self, raw: bytes) -> str:
        """``raw``, the bytes just taken, decoded as UTF-8."""
        try:
            return raw.decode()
        except UnicodeDecodeError as error:
            raise self.error(f"the text at offset {self.pos - len(raw)} is not UTF-8 ({error.reason})") from error

    def array(self, dtype: np.dtype, count: int) -> np.ndarray:
        return np.frombuffer(self.take(dtype.itemsize * count), dtype, count)

    def mask(self, size: int) -> np.ndarray:
        """A NodeMask of ``size`` bits (little-endian 64-bit words) as (size,) bool."""
        return np.unpackbits(self.array(np.dtype(np.uint8), size // 8), bitorder="little").astype(bool)

    def metamap(self) -> dict:
        meta = {}
        for _ in range(self.unpack("<I")):
            key, kind = self.string(), self.string()
            raw = self.take(self.unpack("<I"))
            if kind == "string":
                meta[key] = self.text(raw)
            elif kind in META_FORMATS and len(raw) == struct.calcsize(META_FORMATS[kind]):
                value = struct.unpack(META_FORMATS[kind], raw)
                meta[key] = value[0] if len(value) == 1 else value
            else:
                meta[key] = raw
        return meta


def read_vdb(path: str | os.PathLike) -> dict[str, VdbGrid]:
    """Every grid of a .vdb file, by name (see the module docstring for what is supported)."""
    stream = _Stream(path)
    magic, version, _major, _minor, has_offsets = stream.unpack("<qIIIB")
    if magic != VDB_MAGIC:
        raise stream.error("not an OpenVDB file (bad magic number)")
    if version not in FILE_VERSIONS:
        raise stream.error(f"file format version {version} unsupported (reads {FILE_VERSIONS[0]}-{FILE_VERSIONS[-1]})")
    if not has_offsets:
        raise stream.error("written without grid offsets (as a stream): unsupported")
    stream.take(UUID_CHARS)
    stream.metamap()  # file-level metadata
    grids = {}
    for _ in range(stream.unpack("<i")):
        unique, grid_type, parent = stream.string(), stream.string(), stream.string()
        grid_pos, block_pos, end_pos = stream.unpack("<qqq")
        name = unique.split(UNIQUE_NAME_SEPARATOR)[0]
        if parent:
            raise stream.error(f"grid {name!r} is an instance of {parent!r}: instancing unsupported")
        if name in grids:
            raise stream.error(f"two grids named {name!r}: unsupported")
        tree = grid_type.removesuffix(HALF_SUFFIX)
        if tree not in TREE_TYPES:
            raise stream.error(f"grid {name!r}: tree type {grid_type!r} unsupported (reads {', '.join(TREE_TYPES)})")
        stream.pos = grid_pos
        grids[name] = _read_grid(stream, name, tree, grid_type.endswith(HALF_SUFFIX), block_pos)
        stream.pos = end_pos
    return grids


def _read_transform(stream: _Stream, grid: str) -> tuple[np.ndarray, np.ndarray]:
    """(voxel_size (3,), translation (3,)) of the grid's map: index -> world = index * voxel_size + translation."""
    kind, vec3d = stream.string(), np.dtype("<3f8")
    if kind in ("UniformScaleTranslateMap", "ScaleTranslateMap"):
        fields = stream.array(vec3d, 6)  # translation, scale, voxel size, inverse scale, 1/scale^2, 1/(2 scale)
        return fields[2].copy(), fields[0].copy()
    if kind in ("UniformScaleMap", "ScaleMap"):
        fields = stream.array(vec3d, 5)  # scale, voxel size, inverse scale, 1/scale^2, 1/(2 scale)
        return fields[1].copy(), np.zeros(3)
    if kind == "TranslationMap":
        return np.ones(3), stream.array(vec3d, 1)[0].copy()
    raise stream.error(f"grid {grid!r}: transform {kind!r} unsupported (reads scale and translation maps)")


@dataclass
class _Tree:
    """Reading state of one tree: the stream, how its values are stored, and what was found so far."""

    stream: _Stream
    grid: str
    compression: int
    value: np.dtype  # in memory: float32 or (float32, 3)
    stored: np.dtype  # on disk: the same, or its 16-bit half
    background: np.ndarray
    tiles: list  # active tiles: (origin (3,), edge in voxels, value)
    leaves: list  # (origin (3,), value mask (512,)) in file order

    def values(self, count: int, active: np.ndarray) -> np.ndarray:
        """A node's ``count`` values (``active`` its value mask), undoing the compression of Compression.h."""
        stream = self.stream
        code = stream.unpack("<b")
        if not NO_MASK_OR_INACTIVE_VALS <= code <= NO_MASK_AND_ALL_VALS:
            raise stream.error(f"grid {self.grid!r}: unknown per-node compression byte {code} at {stream.pos - 1}")
        inactive = [self.background if code == NO_MASK_OR_INACTIVE_VALS else -self.background, self.background]
        if code in (NO_MASK_AND_ONE_INACTIVE_VAL, MASK_AND_ONE_INACTIVE_VAL, MASK_AND_TWO_INACTIVE_VALS):
            inactive[0] = stream.array(self.value, 1)[0]  # full precision even in half-float grids
        if code == MASK_AND_TWO_INACTIVE_VALS:
            inactive[1] = stream.array(self.value, 1)[0]
        selected = np.zeros(count, bool)
        if code in (MASK_AND_NO_INACTIVE_VALS, MASK_AND_ONE_INACTIVE_VAL, MASK_AND_TWO_INACTIVE_VALS):
            selected = stream.mask(count)
        sparse = bool(self.compression & COMPRESS_ACTIVE_MASK) and code != NO_MASK_AND_ALL_VALS
        stored = self._chunk(int(active.sum()) if sparse else count)
        if len(stored) == count:
            return stored
        values = np.empty((count, *self.value.shape), np.float32)
        values[:] = inactive[0]
        values[selected] = inactive[1]
        values[active] = stored
        return values

    def _chunk(self, count: int) -> np.ndarray:
        """``count`` stored values: raw, or an int64 byte count (negative: raw follows) and a zip/Blosc block."""
        stream, nbytes = self.stream, count * self.stored.itemsize
        if count == 0 and self.stored != self.value:
            return np.zeros((0, *self.value.shape), np.float32)  # half floats: nothing is written for no values
        if not self.compression & (COMPRESS_ZIP | COMPRESS_BLOSC):
            raw = stream.take(nbytes)
        else:
            size = stream.unpack("<q")
            if size <= 0:
                raw = stream.take(-size)
            elif self.compression & COMPRESS_BLOSC:
                import blosc  # only Blosc-compressed files need python-blosc

                block = stream.take(size)
                try:
                    raw = blosc.decompress(block)
                except blosc.blosc_extension.error as error:
                    raise stream.error(
                        f"grid {self.grid!r}: the Blosc block at offset {stream.pos - size} is corrupt ({error})"
                    ) from error
            else:
                try:
                    raw = zlib.decompress(stream.take(size))
                except zlib.error as error:
                    raise stream.error(
                        f"grid {self.grid!r}: the zip block at offset {stream.pos - size} is corrupt ({error})"
                    ) from error
            if len(raw) != nbytes:
                raise stream.error(f"grid {self.grid!r}: a value block holds {len(raw)} bytes, expected {nbytes}")
        return np.frombuffer(raw, self.stored, count).astype(np.float32)

    def internal(self, origin: np.ndarray, level: int) -> None:
        """Read the topology of the internal node at ``origin`` (level 0: the 32^3 node under the root)."""
        log2, child_edge = NODE_LOG2[level], 1 << sum(NODE_LOG2[level + 1 :])
        size = 1 << 3 * log2
        children, active = self.stream.mask(size), self.stream.mask(size)
        values = self.values(size, active)
        for offset in np.flatnonzero(active & ~children):
            self.tiles.append((origin + _offset_to_xyz(offset, log2) * child_edge, child_edge, values[offset]))
        for offset in np.flatnonzero(children):
            child = origin + _offset_to_xyz(offset, log2) * child_edge
            if level + 2 == len(NODE_LOG2):
                self.leaves.append((child, self.stream.mask(LEAF_SIZE)))
            else:
                self.internal(child, level + 1)


def _offset_to_xyz(offset: int, log2: int) -> np.ndarray:
    """Child (x, y, z) of a node's linear offset: x-major, ``offset = (x << 2 log2) | (y << log2) | z``."""
    return (np.int64(offset) >> np.array([2 * log2, log2, 0])) & ((1 << log2) - 1)


def _read_grid(stream: _Stream, name: str, tree_type: str, half: bool, block_pos: int) -> VdbGrid:
    compression = stream.unpack("<I")
    metadata = stream.metamap()
    voxel_size, translation = _read_transform(stream, name)
    value_type, shape = TREE_TYPES[tree_type]
    value = np.dtype((np.dtype("<f4"), shape))
    if stream.unpack("<i") != 1:
        raise stream.error(f"grid {name!r}: multi-buffer trees unsupported")
    background = stream.array(value, 1)[0].astype(np.float32)
    tree = _Tree(stream, name, compression, value, np.dtype((np.dtype("<f2"), shape)) if half else value, background, [], [])
    root_edge = 1 << sum(NODE_LOG2)
    tile_count, child_count = stream.unpack("<II")
    for _ in range(tile_count):
        origin, tile_value, tile_active = np.array(stream.unpack("<3i")), stream.array(value, 1)[0], stream.unpack("<?")
        if tile_active:
            tree.tiles.append((origin, root_edge, tile_value))
    for _ in range(child_count):
        tree.internal(np.array(stream.unpack("<3i"), np.int64), 0)
    stream.pos = block_pos
    leaves = []
    for origin, mask in tree.leaves:
        if not np.array_equal(stream.mask(LEAF_SIZE), mask):
            raise stream.error(f"grid {name!r}: leaf at {origin.tolist()} has a buffer mask unlike its topology")
        leaves.append((origin, mask, tree.values(LEAF_SIZE, mask)))
    return _densify(stream, name, value_type, voxel_size, translation, background, metadata, tree.tiles, leaves)


def _densify(stream, name, value_type, voxel_size, translation, background, metadata, tiles, leaves) -> VdbGrid:
    """Gather active tiles and leaf voxels into one dense array over their bounding box."""
    edge = 1 << NODE_LOG2[-1]
    boxes = [(origin, origin + size - 1) for origin, size, _ in tiles]
    for origin, mask, _ in leaves:
        ijk = np.argwhere(mask.reshape(edge, edge, edge))
        if len(ijk):
            boxes.append((origin + ijk.min(0), origin + ijk.max(0)))
    lo = np.min([b[0] for b in boxes], 0) if boxes else np.zeros(3, np.int64)
    dims = (np.max([b[1] for b in boxes], 0) - lo + 1) if boxes else np.zeros(3, np.int64)
    if math.prod(dims.tolist()) > MAX_DENSE_VOXELS:  # Python ints: a corrupt box's int64 product could wrap
        raise stream.error(f"grid {name!r}: active bounding box {dims.tolist()} is too large to make dense")
    values = np.empty((*dims, *background.shape), np.float32)
    values[:] = background
    active = np.zeros(dims, bool)
    for origin, size, tile_value in tiles:
        box = tuple(slice(a, a + size) for a in origin - lo)
        values[box], active[box] = tile_value, True
    for origin, mask, leaf_values in leaves:
        start, stop = np.maximum(origin, lo), np.minimum(origin + edge, lo + dims)
        if np.any(stop <= start):
            continue  # no active voxel
        inside = tuple(slice(a, b) for a, b in zip(start - origin, stop - origin))
        box = tuple(slice(a, b) for a, b in zip(start - lo, stop - lo))
        on = mask.reshape(edge, edge, edge)[inside]
        values[box][on] = leaf_values.reshape(edge, edge, edge, *background.shape)[inside][on]
        active[box] |= on
    return VdbGrid(name, value_type, voxel_size, translation, lo.astype(np.int64), values, active, background, metadata)
