"""export: asset.h5 and sim/*.h5 -> OpenVDB sequences (vdb/{sequence}/density.NNNN.vdb), PLY splats, export.done."""

import json
from pathlib import Path

from wildsmoke.io.asset import read_frames_of, read_grid, read_simulation
from wildsmoke.io.atomic import atomic_path
from wildsmoke.io.ply import write_splat_sequence
from wildsmoke.io.provenance import make_provenance
from wildsmoke.io.runlog import progress, start
from wildsmoke.io.vdb import verify_vdb_sequence, write_vdb_sequence

log = start(snakemake.log[0], "export", snakemake.output, snakemake.threads)
vdb_root, ply_root = Path(snakemake.output.vdb), Path(snakemake.output.ply)
simulations = {name: path for name, path in snakemake.input.items() if name != "asset"}

sequences = {"reconstruction": read_grid(snakemake.input.asset)}
sequences.update({name: read_simulation(path) for name, path in simulations.items()})

report = {"up_axis": "y", "vdb": {}, "ply": {}}
for name, (density, velocity, origin, voxel) in sequences.items():
    paths = write_vdb_sequence(vdb_root / name, density, velocity, origin, voxel)
    with progress(len(paths), f"verify {name}") as bar:
        report["vdb"][name] = verify_vdb_sequence(paths, density, velocity, origin, voxel, on_file=bar.update)
    worst = report["vdb"][name]["max_value_error"]
    log.info("vdb %s: %d files, read back by the independent reader, largest value error %s", name, len(paths), worst)

frames = read_frames_of(snakemake.input.asset, "visual")
report["ply"] = write_splat_sequence(ply_root, frames)
log.info("ply: %d frames", len(frames))

report["provenance"] = make_provenance("export", dict(snakemake.params.items()), dict(snakemake.input.items()))
with atomic_path(snakemake.output.done) as tmp:
    Path(tmp).write_text(json.dumps(report, indent=1) + "\n")
