# The trade-off on scenes of our own, where the presets (wildsmoke/presets.py) are chosen: the
# fast preset and one knob at a time (seeds nobody scores):
#   snakemake --cores 2 results/tradeoff/tradeoff.png --configfile config.yaml bench/tradeoff_own.yaml
suite:
  own_light: {frames: 64, size: 128, seed: 301, smoke: light, background: photo, camera: orbit}
  own_dense: {frames: 64, size: 128, seed: 302, smoke: dense, background: photo, camera: orbit}
tradeoff:
  scenes: [own_light, own_dense]
  points:
    fast: {preset: fast}
    iterations_half:
      settings:
        physical: {first_frame_iterations: 100, iterations_per_frame: 10}
        visual: {first_frame_iterations: 150, iterations_per_frame: 20}
    particles_half:
      settings: {visual: {copies_per_point: 4}}
    views_two:
      settings: {views: {offsets: [-20, 20]}}
    pbf_half:
      settings: {physical: {pbf: {solver_iterations: 5}}}
    dehaze_third:
      settings: {dehaze: {iterations: 100}}
