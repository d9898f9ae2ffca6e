"""physical: PBF particles fitted to the smoke, then simulated into the future -> physical.h5, physical.png."""

from wildsmoke.config import stage_config, stage_configs
from wildsmoke.core.preview import curve
from wildsmoke.io.h5 import read_h5, write_h5
from wildsmoke.io.png import write_png
from wildsmoke.io.provenance import make_provenance
from wildsmoke.io.runlog import progress, start
from wildsmoke.io.scene import read_supervision
from wildsmoke.particles.gaussians import Switches
from wildsmoke.particles.pbf.solver import PBFConfig
from wildsmoke.particles.physical import PhysicalConfig, physical_file, physical_summary, train_physical

log = start(snakemake.log[0], "physical", snakemake.output, snakemake.threads)
from wildsmoke.core.taichi_runtime import init  # noqa: E402  (after the log: taichi prints at start)

device = f"taichi {init(snakemake.threads)}, torch cpu"  # the taichi kernels run on CUDA when torch sees a GPU
log.info("device: %s", device)

config, pbf_config = stage_configs(snakemake.params.settings, "physical", PhysicalConfig, "pbf", PBFConfig)
switches = stage_config(Switches, dict(snakemake.params.switches), "ablation")
train, total = snakemake.params.train, snakemake.params.total
views = snakemake.input.get("views") if switches.multiview else None
supervision, fps = read_supervision(
    snakemake.input.smoke, snakemake.input.frames, snakemake.input.cameras, views, train, switches
)
(points,) = read_h5(snakemake.input.points, "points")

with progress(total, "physical frames") as bar:
    result = train_physical(supervision, points, fps, config, pbf_config, switches, total, on_frame=lambda t: bar.update(1))
for line in physical_summary(result, train, total):
    log.info("%s", line)

provenance = make_provenance("physical", dict(snakemake.params.items()), dict(snakemake.input.items()), device)
datasets, attrs = physical_file(result, train, fps, pbf_config)
write_h5(snakemake.output.physical, datasets, provenance, attrs=attrs)
write_png(snakemake.output.preview, curve(result.losses.tolist()), provenance)
