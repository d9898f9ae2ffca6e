# Accuracy against time (issue 27, rule tradeoff): every point a copy of every base scene run
# through the workflow with its own settings, named BASE-POINT; each base is its own point `default`.
#   snakemake --cores 2 results/tradeoff/tradeoff.png --configfile config.yaml bench/dev.yaml bench/tradeoff.yaml
# The presets (wildsmoke/presets.py) were chosen on scenes of our own (bench/tradeoff_own.yaml), not on these.
tradeoff:
  scenes: [dev_light, dev_dense]
  points:
    iterations_half:
      settings:
        physical: {first_frame_iterations: 100, iterations_per_frame: 10}
        visual: {first_frame_iterations: 150, iterations_per_frame: 20}
    iterations_double:
      settings:
        physical: {first_frame_iterations: 400, iterations_per_frame: 40}
        visual: {first_frame_iterations: 600, iterations_per_frame: 80}
    particles_half:
      settings: {visual: {copies_per_point: 4}}
    particles_double:
      settings: {visual: {copies_per_point: 16}}
    views_two:
      settings: {views: {offsets: [-20, 20]}}
    pbf_half:
      settings: {physical: {pbf: {solver_iterations: 5}}}
    dehaze_third:
      settings: {dehaze: {iterations: 100}}
    size_96:
      settings: {ingest: {max_size: 96}}
