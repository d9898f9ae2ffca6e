"""export: asset.h5 and sim/*.h5 -> OpenVDB sequences (vdb/{sequence}/density.NNNN.vdb), PLY splats, export.done."""

import json
from pathlib import Path

import numpy as np

from wildsmoke.io.asset import read_frames_of, read_grid, read_simulation
from wildsmoke.io.atomic import atomic_path
from wildsmoke.io.ply import write_splat_ply
from wildsmoke.io.provenance import make_provenance
from wildsmoke.io.runlog import progress, start
from wildsmoke.io.vdb import verify_vdb_file, write_vdb_sequence

log = start(snakemake.log[0], "export", snakemake.output)
vdb_root, ply_root = Path(snakemake.output.vdb), Path(snakemake.output.ply)
simulations = {name: path for name, path in snakemake.input.items() if name != "asset"}

sequences = {"reconstruction": read_grid(snakemake.input.asset)}
sequences.update({name: read_simulation(path) for name, path in simulations.items()})

report = {"up_axis": "y", "vdb": {}, "ply": {}}
for name, (density, velocity, origin, voxel) in sequences.items():
    paths = write_vdb_sequence(vdb_root / name, density, velocity, origin, voxel)
    worst = {"density": 0.0, "vel": 0.0}
    with progress(len(paths), f"verify {name}") as bar:
        for t, path in enumerate(paths):
            checked = verify_vdb_file(path, density[t], velocity[t], origin, voxel)
            for grid in worst:
                worst[grid] = max(worst[grid], checked[grid]["value_error"])
            bar.update(1)
    report["vdb"][name] = {
        "files": len(paths),
        "first": str(paths[0]),
        "voxel_size": voxel,
        "origin": np.asarray(origin).tolist(),
        "max_value_error": worst,
    }
    log.info("vdb %s: %d files, read back by the independent reader, largest value error %s", name, len(paths), worst)

frames = read_frames_of(snakemake.input.asset, "visual")
ply_root.mkdir(parents=True, exist_ok=True)
for t, frame in enumerate(frames):
    write_splat_ply(
        ply_root / f"frame.{t + 1:04d}.ply",
        frame["positions"],
        frame["colors"],
        frame["scales"],
        frame["opacities"],
        frame["rotations"],
    )
report["ply"] = {"files": len(frames), "first": str(ply_root / "frame.0001.ply"), "splats": [len(f["positions"]) for f in frames]}
log.info("ply: %d frames", len(frames))

report["provenance"] = make_provenance("export", dict(snakemake.params.items()), dict(snakemake.input.items()))
with atomic_path(snakemake.output.done) as tmp:
    Path(tmp).write_text(json.dumps(report, indent=1) + "\n")
