"""The ``wildsmoke`` command: ``wildsmoke inspect FILE`` summarises a stage output."""

import argparse
import json
import sys
from pathlib import Path

import h5py
import numpy as np

from wildsmoke.io.png import PROVENANCE_KEY, read_png_text


def _provenance_lines(provenance: dict) -> list[str]:
    lines = [f"stage: {provenance.get('stage')}", f"wildsmoke version: {provenance.get('wildsmoke_version')}"]
    lines.append("params: " + json.dumps(provenance.get("params", {}), sort_keys=True, default=str))
    for name, entry in provenance.get("inputs", {}).items():
        lines.append(f"input {name}: {entry['path']} sha256 {entry['sha256'][:16]}")
    return lines


def _h5_lines(path: Path) -> tuple[list[str], dict | None]:
    lines, provenance = [], None
    with h5py.File(path, "r") as f:
        for key, value in f.attrs.items():
            if key == "provenance":
                provenance = json.loads(value)
            else:
                lines.append(f"attribute {key}: {np.asarray(value).tolist()}")

        def visit(name, item):
            if isinstance(item, h5py.Dataset):
                data = item[()]
                stats = ""
                if data.size and np.issubdtype(data.dtype, np.number):
                    stats = f" min {np.nanmin(data):.4g} max {np.nanmax(data):.4g} mean {np.nanmean(data):.4g}"
                extra = "".join(f" {k}={v}" for k, v in item.attrs.items())
                lines.append(f"dataset {name}: {data.dtype} {data.shape}{stats}{extra}")

        f.visititems(visit)
    return lines, provenance


def inspect(path: Path) -> str:
    """A human-readable summary of a results file (h5, png, json, done, pt, vdb or ply) and its provenance."""
    if not path.exists():
        raise ValueError(f"{path}: no such file")
    suffix = path.suffix.lower()
    provenance, lines = None, []
    if suffix == ".h5":
        lines, provenance = _h5_lines(path)
        with h5py.File(path, "r") as f:
            is_asset = all(group in f for group in ("cameras", "visual", "physical", "grid"))
        if is_asset:
            from wildsmoke.io.asset import summary

            lines = summary(path) + lines
    elif suffix == ".png":
        text = read_png_text(path).get(PROVENANCE_KEY.decode())
        provenance = json.loads(text) if text else None
    elif suffix in (".json", ".done"):
        content = json.loads(path.read_text())
        provenance = content.get("provenance")
        lines = [f"{k}: {v}" for k, v in sorted(content.get("metrics", {}).items())]
        lines += [f"vdb {name}: {v['files']} files from {v['first']}, read back with largest value error {v['max_value_error']}"
                  for name, v in content.get("vdb", {}).items()]
        if "ply" in content:
            lines.append(f"ply: {content['ply']['files']} files from {content['ply']['first']}")
    elif suffix == ".vdb":
        from wildsmoke.io.vdb import read_vdb

        for name, grid in read_vdb(path).items():
            lines.append(f"grid {name} ({grid.value_type}): {int(grid.active.sum()) if grid.values.size else 0} active voxels "
                         f"from index {grid.index_min.tolist()}, voxel size {grid.voxel_size.tolist()}, "
                         f"translation {np.round(grid.translation, 6).tolist()}, metadata "
                         f"{ {k: v for k, v in grid.metadata.items() if isinstance(v, str)} }")
    elif suffix == ".ply":
        from wildsmoke.io.ply import read_splat_ply

        lines = [f"splats: {len(read_splat_ply(path)['positions'])} (3D Gaussian splatting layout)"]
    elif suffix == ".pt":
        import torch

        content = torch.load(path, map_location="cpu", weights_only=True)
        provenance = content.get("provenance")
        state = content.get("state_dict", {})
        lines = [f"tensors: {len(state)}, parameters: {sum(v.numel() for v in state.values())}"]
    else:
        raise ValueError(f"{path}: unknown type {suffix!r}, expected .h5, .png, .json, .done, .pt, .vdb or .ply")
    head = [f"{path}"] + (_provenance_lines(provenance) if provenance else ["provenance: none"])
    return "\n".join(head + lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="wildsmoke", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)
    inspect_parser = commands.add_parser("inspect", help="summarise a results file and its provenance")
    inspect_parser.add_argument("file", type=Path)
    args = parser.parse_args(argv)
    try:
        print(inspect(args.file))
    except ValueError as error:
        print(f"wildsmoke: error: {error}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
