"""The ``wildsmoke`` command: ``inspect FILE`` summarises a stage output; ``new NAME VIDEO`` writes a scene
file for one clip; ``status NAME`` shows which of its stages are done, stale, missing or running."""

import argparse
import itertools
import json
import math
import sys
import zipfile
import zlib
from collections.abc import Iterator
from pathlib import Path

import h5py
import numpy as np

from wildsmoke.io.png import PROVENANCE_KEY, read_png_text

STATS_BLOCK_BYTES = 8 << 20  # datasets are summarised this many bytes at a time: inspect's memory stays near
#                              1.5x this (the block and its NaN masks) however large the file, as a 400 MB frames.h5
EXPECTED = {  # what inspect reads, by suffix: the "(expected ...)" of its error messages
    ".h5": "an HDF5 file as wildsmoke writes it",
    ".png": "a PNG image",
    ".json": "a JSON object, as metrics.json",
    ".done": "a JSON object, as export.done",
    ".pt": "a torch.save zip archive of a dict with state_dict and provenance",
    ".vdb": "an OpenVDB file, format 222-224, of float or vec3s grids",
    ".ply": "a binary little-endian PLY of 3D Gaussian splats",
}
ZIP_ERRORS = (  # what zipfile raises on a damaged archive (found by flipping bytes of a torch.save file)
    zipfile.BadZipFile,  # its own: no central directory, a bad header
    EOFError,  # a member cut short
    zlib.error,  # bad deflate data
    OSError,  # a seek before byte 0
    NotImplementedError,  # an unknown compression method
    RuntimeError,  # a set "encrypted" flag
)


def _object(value, where: str, *keys: str) -> dict:
    """``value`` if it is a dict (a JSON object) holding ``keys``; else a ValueError saying what ``where`` is."""
    if not isinstance(value, dict):
        raise ValueError(f"{where} is of type {type(value).__name__}, not a dict")
    if missing := [key for key in keys if key not in value]:
        raise ValueError(f"{where} lacks {', '.join(missing)}")
    return value


def _provenance_lines(provenance) -> list[str]:
    provenance = _object(provenance, "provenance")
    lines = [f"stage: {provenance.get('stage')}", f"wildsmoke version: {provenance.get('wildsmoke_version')}"]
    lines.append("params: " + json.dumps(provenance.get("params", {}), sort_keys=True, default=str))
    for name, entry in _object(provenance.get("inputs", {}), "provenance inputs").items():
        entry = _object(entry, f"provenance input {name}", "path", "sha256")
        lines.append(f"input {name}: {entry['path']} sha256 {str(entry['sha256'])[:16]}")
    return lines


def _blocks(dataset: h5py.Dataset) -> Iterator[tuple[slice, ...]]:
    """Slices tiling ``dataset`` in blocks of whole HDF5 chunks, of at most STATS_BLOCK_BYTES (or one chunk, if larger).

    Axis 0 is cut first (to a multiple of the chunk's extent), then axis 1 if one chunk's extent along
    axis 0 is still too large, and so on (a contiguous dataset's "chunk" is one element); as blocks hold
    whole chunks, each chunk is decompressed once.
    """
    shape, unit = dataset.shape, dataset.chunks or (1,) * dataset.ndim
    block = list(shape)
    for axis in range(dataset.ndim):
        per_index = dataset.dtype.itemsize * math.prod(block[:axis]) * math.prod(block[axis + 1 :])
        if per_index * block[axis] <= STATS_BLOCK_BYTES:
            break
        block[axis] = min(shape[axis], max(unit[axis], STATS_BLOCK_BYTES // per_index // unit[axis] * unit[axis]))
    for start in itertools.product(*(range(0, n, b) for n, b in zip(shape, block))):
        yield tuple(slice(s, min(s + b, n)) for s, b, n in zip(start, block, shape))


def _block_stats(block: np.ndarray) -> tuple:
    """(min, max, float64 sum, count) of the non-NaN values of ``block`` (any shape), then its count of NaN and ±inf."""
    nan = np.isnan(block)
    count = block.size - int(np.count_nonzero(nan))
    nonfinite = block.size - int(np.count_nonzero(np.isfinite(block)))
    if not count:
        return np.nan, np.nan, 0.0, 0, nonfinite
    return np.nanmin(block), np.nanmax(block), float(np.sum(block, where=~nan, dtype=np.float64)), count, nonfinite


def _stats(dataset: h5py.Dataset) -> str:
    """' min .. max .. mean ..' of a numeric dataset, NaN left out as by np.nanmin/nanmax/nanmean, then
    ' non-finite N' if any value is NaN or infinite; read block by block (_blocks). '' if not numeric or empty."""
    if not dataset.size or not (np.issubdtype(dataset.dtype, np.integer) or np.issubdtype(dataset.dtype, np.floating)):
        return ""
    low, high, total, count, nonfinite = zip(*(_block_stats(dataset[box]) for box in _blocks(dataset)))
    kept = sum(count)
    mean = sum(total) / kept if kept else np.nan
    text = f" min {np.fmin.reduce(low):.4g} max {np.fmax.reduce(high):.4g} mean {mean:.4g}"
    return text + (f" non-finite {sum(nonfinite)}" if sum(nonfinite) else "")


def _h5_lines(path: Path) -> tuple[list[str], dict | None]:
    lines, provenance = [], None
    try:
        with h5py.File(path, "r") as f:
            for key, value in f.attrs.items():
                if key == "provenance":
                    try:
                        provenance = json.loads(value)
                    except (TypeError, json.JSONDecodeError) as error:
                        raise ValueError(f"{path}: attribute provenance is not JSON text ({error})") from error
                else:
                    lines.append(f"attribute {key}: {np.asarray(value).tolist()}")

            datasets = []

            def collect(name, item):  # only collects: h5py's RuntimeError below is then the file's, not ours
                if isinstance(item, h5py.Dataset):
                    datasets.append((name, item))

            try:
                f.visititems(collect)
            except RuntimeError as error:  # h5py's error for a damaged object header or B-tree met on the way
                raise ValueError(f"{path}: damaged HDF5 structure: {error}") from error
            for name, item in datasets:
                extra = "".join(f" {k}={v}" for k, v in item.attrs.items())
                lines.append(f"dataset {name}: {item.dtype} {item.shape}{_stats(item)}{extra}")
            is_asset = all(group in f for group in ("cameras", "visual", "physical", "grid"))
        if is_asset:
            from wildsmoke.io.asset import summary

            lines = summary(path) + lines
    except OSError as error:  # h5py's error for a file that is not HDF5, is truncated, or has a damaged block
        raise ValueError(f"{path}: not a readable HDF5 file: {error}") from error
    return lines, provenance


def _png_lines(path: Path) -> tuple[list[str], dict | None]:
    text = read_png_text(path).get(PROVENANCE_KEY.decode())
    return [], (_json(text, f"{path}: tEXt provenance") if text else None)


def _json(text: str, where: str):
    """``text`` parsed as JSON; a ValueError naming ``where`` and the place of a syntax error."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as error:
        raise ValueError(f"{where}: not valid JSON: {error.msg} at line {error.lineno} column {error.colno}") from error


def _report_lines(path: Path) -> tuple[list[str], dict | None]:
    """A .json (metrics) or .done (stage report) file."""
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as error:
        raise ValueError(f"{path}: byte {error.start} is not UTF-8 text") from error
    content = _object(_json(text, str(path)), "the top level")
    lines = [f"{k}: {v}" for k, v in sorted(_object(content.get("metrics", {}), "metrics").items())]
    for name, v in _object(content.get("vdb", {}), "vdb").items():
        v = _object(v, f"vdb {name}", "files", "first", "max_value_error")
        lines.append(
            f"vdb {name}: {v['files']} files from {v['first']}, read back with largest value error {v['max_value_error']}"
        )
    if "ply" in content:
        ply = _object(content["ply"], "ply", "files", "first")
        lines.append(f"ply: {ply['files']} files from {ply['first']}")
    return lines, content.get("provenance")


def _vdb_lines(path: Path) -> tuple[list[str], dict | None]:
    from wildsmoke.io.vdb import read_vdb

    lines = []
    for name, grid in read_vdb(path).items():
        lines.append(
            f"grid {name} ({grid.value_type}): {int(grid.active.sum()) if grid.values.size else 0} active voxels "
            f"from index {grid.index_min.tolist()}, voxel size {grid.voxel_size.tolist()}, "
            f"translation {np.round(grid.translation, 6).tolist()}, metadata "
            f"{ {k: v for k, v in grid.metadata.items() if isinstance(v, str)} }"
        )
    return lines, None


def _ply_lines(path: Path) -> tuple[list[str], dict | None]:
    from wildsmoke.io.ply import read_splat_ply

    return [f"splats: {len(read_splat_ply(path)['positions'])} (3D Gaussian splatting layout)"], None


def _pt_lines(path: Path) -> tuple[list[str], dict | None]:
    import torch

    from wildsmoke.io.checkpoint import read_torch_checkpoint

    with path.open("rb") as file:  # torch.save writes zip archives (since torch 1.6); torch.load checks no CRC
        try:
            with zipfile.ZipFile(file) as archive:
                damaged = archive.testzip()
        except ZIP_ERRORS as error:
            raise ValueError(
                f"{path}: not a readable zip archive, as torch.save writes ({error or type(error).__name__})"
            ) from error
    if damaged is not None:
        raise ValueError(f"{path}: corrupt: archive member {damaged!r} fails its CRC")
    content = _object(read_torch_checkpoint(path), "the checkpoint")
    state = _object(content.get("state_dict", {}), "state_dict")
    if not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise ValueError(f"{path}: state_dict holds values other than tensors")
    lines = [f"tensors: {len(state)}, parameters: {sum(v.numel() for v in state.values())}"]
    return lines, content.get("provenance")


READERS = {
    ".h5": _h5_lines,
    ".png": _png_lines,
    ".json": _report_lines,
    ".done": _report_lines,
    ".pt": _pt_lines,
    ".vdb": _vdb_lines,
    ".ply": _ply_lines,
}


def inspect(path: Path) -> str:
    """A human-readable summary of a results file (h5, png, json, done, pt, vdb or ply) and its provenance.

    Raises ValueError, one line naming ``path``, when the file is missing, unreadable, or not what its suffix says.
    """
    if not path.exists():
        raise ValueError(f"{path}: no such file")
    suffix = path.suffix.lower()
    if suffix not in READERS:
        raise ValueError(f"{path}: unknown type {suffix!r}, expected .h5, .png, .json, .done, .pt, .vdb or .ply")
    if not path.is_file():
        raise ValueError(f"{path}: not a file (expected {EXPECTED[suffix]})")
    try:
        lines, provenance = READERS[suffix](path)
        head = _provenance_lines(provenance) if provenance else ["provenance: none"]
    except ValueError as error:
        message = " ".join(str(error).splitlines())
        message = message if message.startswith(f"{path}: ") else f"{path}: {message}"
        raise ValueError(f"{message} (expected {EXPECTED[suffix]})") from error
    except OSError as error:  # the file is there but cannot be read: permissions, I/O error
        raise ValueError(f"{path}: cannot be read: {error.strerror or error}") from error
    return "\n".join([f"{path}"] + head + lines)


SCENE_FOLDER = Path("scenes")  # where ``wildsmoke new`` writes NAME.yaml, beside config.yaml
TRAIN_SHARE = 0.89  # frames.train = round(TRAIN_SHARE * frames.total): the rest are future frames (the paper's split)
STATUS_TARGET = "results/{name}/export.done"  # the asset, its simulations and their export


def _as_given(path: Path) -> str:
    """``path`` relative to the working directory when it is inside it (the workflow's root), else absolute."""
    resolved, root = path.resolve(), Path.cwd().resolve()
    return str(resolved.relative_to(root)) if resolved.is_relative_to(root) else str(resolved)


def new_scene(args) -> tuple[Path, str]:
    """Write the scene file of ``wildsmoke new`` after validating it as the workflow would -> (the file, the command
    that builds it)."""
    import yaml

    from wildsmoke.clean.annotate import working_box
    from wildsmoke.config import ConfigError, check_scenes, schema_errors
    from wildsmoke.io.atomic import atomic_path
    from wildsmoke.io.video import clip_shape

    video = Path(args.video)
    if not video.exists():
        raise ValueError(f"{video}: no such video file or frame folder")
    count, height, width = clip_shape(video, count_frames=True)
    total = args.frames or count
    if not 2 <= total <= count:
        raise ValueError(f"{video}: holds {count} frames; --frames {total}: expected 2 to {count}")
    frames = {"total": total, "train": args.train or round(TRAIN_SHARE * total)}
    scene = {"video": _as_given(video), "smoke": args.smoke, "frames": frames}
    if args.box is not None:
        _, note = working_box(args.box, (height, width), (height, width), "--box")  # refuses a box outside the frame
        if note:
            print(f"wildsmoke: {note}", file=sys.stderr)
        scene["box"] = list(args.box)
    else:
        scene["reference_mask"] = _as_given(Path(args.mask))
    if args.reference_frame:
        scene["reference_frame"] = args.reference_frame
    if args.dust3r is not None:
        scene["dust3r"] = _as_given(Path(args.dust3r))
    config = {"scenes": {args.name: scene}}
    workflow_config = Path("config.yaml")  # the workflow's own, in the folder snakemake runs in
    if workflow_config.exists() and args.name in (yaml.safe_load(workflow_config.read_text()) or {}).get("scenes", {}):
        raise ValueError(f"scene {args.name!r} is in config.yaml already (--configfile would merge the two); choose another name")
    try:
        schema_errors(config, Path(__file__).resolve().parent.parent / "schemas" / "config.schema.yaml")
        check_scenes(config)
    except ConfigError as error:
        raise ValueError(str(error)) from None
    out = Path(args.out or SCENE_FOLDER / f"{args.name}.yaml")
    if out.exists() and not args.force:
        raise ValueError(f"{out}: exists; pass --force to replace it")
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:
        header = f"# wildsmoke new {args.name}: one clip, merged over config.yaml by --configfile\n"
        Path(tmp).write_text(header + yaml.safe_dump(config, sort_keys=False))
    return out, f"snakemake --cores 2 results/{args.name}/asset.h5 --configfile {out}"


def stage_status(summary: str, running: set[str]) -> dict[str, str]:
    """{rule: done | stale | missing | running} from ``snakemake --summary``'s table (tab-separated: output_file,
    date, rule, log, status, plan); ``running``: outputs Snakemake marks incomplete while it holds its lock."""
    states = {}
    rank = {"done": 0, "stale": 1, "missing": 2, "running": 3}  # a rule is as far from done as its worst output
    lines = summary.splitlines()
    header = next((i for i, line in enumerate(lines) if line.startswith("output_file\t")), len(lines))
    for line in lines[header + 1 :]:
        fields = line.split("\t")
        if len(fields) < 6:
            continue
        output, _, rule, _, status, plan = fields[:6]
        if output in running:
            state = "running"
        elif status == "missing":
            state = "missing"
        elif plan.strip() == "no update" and status == "ok":
            state = "done"
        else:
            state = "stale"
        if rank[state] >= rank[states.get(rule, "done")]:
            states[rule] = state
    return states


def running_outputs(root: Path) -> set[str]:
    """Outputs of the jobs a running Snakemake holds: its incomplete markers (file persistence: the base64 of the
    output's path, cut into "@"-prefixed folders when long), while .snakemake/locks holds a lock."""
    import base64

    locks, markers = root / ".snakemake" / "locks", root / ".snakemake" / "incomplete"
    if not locks.is_dir() or not any(locks.iterdir()) or not markers.is_dir():
        return set()
    found = set()
    for marker in markers.rglob("*"):
        if marker.is_file():
            encoded = "".join(part.removeprefix("@") for part in marker.relative_to(markers).parts)  # long: "@" folders
            try:
                found.add(base64.urlsafe_b64decode(encoded + "=" * (-len(encoded) % 4)).decode())
            except (ValueError, UnicodeDecodeError):
                continue  # not a marker of an output
    return found


def scene_status(args) -> str:
    """``wildsmoke status``: each stage of scene ``args.name`` towards its export, as Snakemake sees it now."""
    import subprocess

    from wildsmoke.config import PIPELINE_STAGES

    scene_file = SCENE_FOLDER / f"{args.name}.yaml"
    configs = args.configfile or ([str(scene_file)] if scene_file.exists() else [])
    command = [sys.executable, "-m", "snakemake", "--summary", "--nolock", STATUS_TARGET.format(name=args.name)]
    command += ["--configfile", *configs] if configs else []
    run = subprocess.run(command, capture_output=True, text=True)
    if run.returncode != 0:
        tail = "\n".join(run.stderr.strip().splitlines()[-5:])
        raise ValueError(f"scene {args.name}: snakemake cannot plan {STATUS_TARGET.format(name=args.name)}:\n{tail}")
    states = stage_status(run.stdout, running_outputs(Path.cwd()))
    order = sorted(states, key=lambda rule: PIPELINE_STAGES.index(rule) if rule in PIPELINE_STAGES else len(PIPELINE_STAGES))
    width = max(map(len, states), default=5)
    lines = [f"{'stage':<{width}}  state"] + [f"{rule:<{width}}  {states[rule]}" for rule in order]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="wildsmoke", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)
    inspect_parser = commands.add_parser("inspect", help="summarise a results file and its provenance")
    inspect_parser.add_argument("file", type=Path)
    new = commands.add_parser("new", help="write scenes/NAME.yaml for one clip and print the command that builds it")
    new.add_argument("name", help="the scene's name: results/NAME/...")
    new.add_argument("video", help="mp4/avi/mov file or a folder of png/jpg frames")
    prompt = new.add_mutually_exclusive_group(required=True)
    prompt.add_argument("--box", nargs=4, type=float, metavar=("X0", "Y0", "X1", "Y1"), help="box around the smoke, source px")
    prompt.add_argument("--mask", help="png of the reference frame, nonzero = smoke")
    new.add_argument("--reference-frame", type=int, default=0, help="the frame (from 0) the box or mask annotates")
    new.add_argument("--dust3r", help="dust3r.npz of the clip (DESIGN.md); without it cameras come from the video")
    new.add_argument("--smoke", choices=["light", "dense", "auto"], default="auto")
    new.add_argument("--frames", type=int, help="frames kept from the clip's start (default: all)")
    new.add_argument("--train", type=int, help=f"training frames (default: {TRAIN_SHARE} of --frames)")
    new.add_argument("--out", help="the scene file (default: scenes/NAME.yaml)")
    new.add_argument("--force", action="store_true", help="replace an existing scene file")
    status = commands.add_parser("status", help="which stages of a scene are done, stale, missing or running")
    status.add_argument("name")
    status.add_argument("--configfile", nargs="+", help="config files beside config.yaml (default: scenes/NAME.yaml)")
    args = parser.parse_args(argv)
    try:
        if args.command == "inspect":
            print(inspect(args.file))
        elif args.command == "new":
            out, command = new_scene(args)
            print(f"wrote {out}; build the asset with:\n    {command}")
        else:
            print(scene_status(args))
    except ValueError as error:
        print(f"wildsmoke: error: {error}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
