# The trade-off on scenes of our own, where the presets are chosen (seeds nobody scores):
#   snakemake --cores 2 results/tradeoff/tradeoff.png --configfile config.yaml bench/tradeoff.yaml bench/tradeoff_own.yaml
suite:
  own_light: {frames: 64, size: 128, seed: 301, smoke: light, background: photo, camera: orbit}
  own_dense: {frames: 64, size: 128, seed: 302, smoke: dense, background: photo, camera: orbit}
tradeoff:
  scenes: [own_light, own_dense]
