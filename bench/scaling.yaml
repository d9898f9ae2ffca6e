# How each stage's cost grows (rule scaling, wildsmoke/suite/scaling.py): synthetic scenes made by rule
# synthesize that differ in one thing at a time, frames at a long side of 128 px and long side at 64 frames.
#   snakemake --cores 2 results/scaling/scaling.md --configfile config.yaml bench/scaling.yaml   (hours)
# One seed (201): the same smoke at every size, so only the size changes the cost; nobody tunes on these.
suite:
  scaling_f64_s128: {frames: 64, size: 128, seed: 201, smoke: light, background: photo, camera: orbit}
  scaling_f135_s128: {frames: 135, size: 128, seed: 201, smoke: light, background: photo, camera: orbit}
  scaling_f270_s128: {frames: 270, size: 128, seed: 201, smoke: light, background: photo, camera: orbit}
  scaling_f64_s256: {frames: 64, size: 256, seed: 201, smoke: light, background: photo, camera: orbit}
  scaling_f64_s512: {frames: 64, size: 512, seed: 201, smoke: light, background: photo, camera: orbit}
