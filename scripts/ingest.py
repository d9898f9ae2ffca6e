"""ingest: the clip -> results/{scene}/frames.h5 (T,H,W,3) float32 RGB in [0,1]."""

from wildsmoke.config import stage_config
from wildsmoke.core.preview import strip
from wildsmoke.io.h5 import write_h5
from wildsmoke.io.png import write_png
from wildsmoke.io.provenance import file_sha256, make_provenance
from wildsmoke.io.runlog import start
from wildsmoke.io.video import IngestConfig, read_clip

log = start(snakemake.log[0], "ingest", snakemake.output, snakemake.threads)

config = stage_config(IngestConfig, snakemake.params.settings, "ingest")
source = snakemake.params.source
clip = read_clip(source, snakemake.params.total, config.max_size)
frames, (source_height, source_width) = clip.frames, clip.source_size
fps = clip.fps if clip.fps is not None else float(config.folder_fps)
height, width = frames.shape[1:3]
log.info("%s: %d frames %dx%d -> %dx%d at %.3g fps", source, len(frames), source_width, source_height, width, height, fps)

provenance = make_provenance("ingest", dict(snakemake.params.items()), {"video": source})
write_h5(
    snakemake.output.frames,
    {"frames": frames},
    provenance,
    attrs={"fps": fps, "source_sha256": file_sha256(source), "source_height": source_height, "source_width": source_width},
)
write_png(snakemake.output.preview, strip([frames]), provenance)
