# A real clip's size (issue 27): the paper's 270 frames at our working size of a 1080p clip (512 px on
# the long side) and at half that, made by rule synthesize from a seed nobody tunes on.
#   snakemake --cores 2 results/clip_f270_s256/cost.md --configfile config.yaml bench/real_clip.yaml   (about half an hour)
#   snakemake --cores 2 results/clip_f270_s512/cost.md --configfile config.yaml bench/real_clip.yaml
suite:
  clip_f270_s256: {frames: 270, size: 256, seed: 202, smoke: light, background: photo, camera: orbit}
  clip_f270_s512: {frames: 270, size: 512, seed: 202, smoke: light, background: photo, camera: orbit}
