# Accuracy against time (issue 27, rule tradeoff): every point a copy of every base scene run
# through the workflow with its own settings, named BASE-POINT; each base is its own point `default`.
# The presets on the development scenes:
#   snakemake --cores 2 results/tradeoff/tradeoff.png --configfile config.yaml bench/dev.yaml bench/tradeoff.yaml
# Where they were chosen, with one knob at a time: bench/tradeoff_own.yaml.
tradeoff:
  scenes: [dev_light, dev_dense]
  points:
    fast: {preset: fast}
    best: {preset: best}
