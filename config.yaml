# wildsmoke configuration: what each scene is, and what the method does.
# Validated against schemas/config.schema.yaml; defaults fill every omitted setting.
# Add scenes with `--configfile my_scenes.yaml` (merged with this file).
scenes:
  toy:
    video: data/toy/video.mp4
    reference_mask: data/toy/reference_mask.png
    smoke: light
    frames: {total: 32, train: 28}
    dust3r: data/toy/dust3r.npz
    gt: data/toy/gt.npz
    simulate:  # results/toy/sim/{name}.h5; units in wildsmoke/simulation.py (cells, video frames)
      wind:
        steps: 40
        effects: {buoyancy: asset, wind: [0.02, 0, 0]}
      obstacle:
        steps: 40
        effects:
          buoyancy: asset
          obstacle: {centre: [27, 72, 21], radius: 8}  # above the plume
