# Test settings: the toy scene twice (toy_copy has identical inputs, for the cache test) and a
# short dehazing fine-tune. Merged over config.yaml with --configfile.
scenes:
  toy:
    simulate:
      wind: {steps: 6}
      obstacle: {steps: 6, effects: {buoyancy: asset, obstacle: {centre: [13, 30, 13], radius: 5}}}
  toy_copy:
    video: data/toy/video.mp4
    reference_mask: data/toy/reference_mask.png
    smoke: light
    frames: {total: 32, train: 28}
    dust3r: data/toy/dust3r.npz
    gt: data/toy/gt.npz
dehaze:
  iterations: 60
physical: {copies_per_point: 2, first_frame_iterations: 10, iterations_per_frame: 2}
visual: {copies_per_point: 2, first_frame_iterations: 10, iterations_per_frame: 2}
asset: {grid_resolution: 24}
