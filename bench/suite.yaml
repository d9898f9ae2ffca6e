# The scene suite: synthetic scenes with full ground truth made by rule synthesize
# (wildsmoke/suite/synthetic.py; each entry is a SceneSpec, its defaults fill the rest) and added to
# `scenes` (rules/common.smk). Tune nowhere on these: they measure what holds on scenes nobody tuned on.
#   snakemake --cores 2 results/suite/extraction.md --configfile config.yaml bench/suite.yaml   (extraction only)
#   snakemake --cores 2 results/suite/suite.md --configfile config.yaml bench/suite.yaml        (every stage: hours)
# Seeds 101-114 (the provided scenes use 1, 2, 3). Twelve-plus 64-frame 128 px scenes are the
# standing benchmark; the two 270-frame 256 px scenes show drift over a paper-length clip.
suite:
  suite_photo_orbit_light: {frames: 64, size: 128, seed: 101, smoke: light, background: photo, camera: orbit}
  suite_photo_orbit_dense: {frames: 64, size: 128, seed: 102, smoke: dense, background: photo, camera: orbit}
  suite_bright_static_light: {frames: 64, size: 128, seed: 103, smoke: light, background: bright, camera: static}
  suite_bright_handheld_dense: {frames: 64, size: 128, seed: 104, smoke: dense, background: bright, camera: handheld}
  suite_sky_rising_light:
    {frames: 64, size: 128, seed: 105, smoke: light, background: sky, camera: rising, pitch_deg: [2, 28]}
  suite_wall_static_light: {frames: 64, size: 128, seed: 106, smoke: light, background: wall, camera: static}
  suite_wall_orbit_dense: {frames: 64, size: 128, seed: 107, smoke: dense, background: wall, camera: orbit}
  suite_grey_dolly_light:  # a dolly-in stands for a zoom: gt.npz has one K for all frames
    {frames: 64, size: 128, seed: 108, smoke: light, background: grey, camera: dolly, radius: [2.5, 1.7]}
  suite_moving_static_light: {frames: 64, size: 128, seed: 109, smoke: light, background: moving, camera: static}
  suite_moving_orbit_dense: {frames: 64, size: 128, seed: 110, smoke: dense, background: moving, camera: orbit}
  suite_photo_handheld_wisps:  # thin wisps: a small, weak source and more wind
    {frames: 64, size: 128, seed: 111, smoke: light, background: photo, camera: handheld, source_radius: 1.5,
     density_scale: 0.5, wind: 0.008}
  suite_sky_orbit_twoplumes: {frames: 64, size: 128, seed: 112, smoke: dense, background: sky, camera: orbit, plumes: 2}
  suite_photo_dolly_leaving:  # close and low: the plume rises out of the top of the frame, the wind pushes it sideways
    {frames: 64, size: 128, seed: 113, smoke: light, background: photo, camera: dolly, radius: [1.5, 1.2],
     target_height: 0.45, wind: 0.012, wind_turn_deg: 30}
  suite_photo_orbit_late:  # smoke absent at first: the source starts at frame 12, annotated at frame 24
    {frames: 64, size: 128, seed: 114, smoke: light, background: photo, camera: orbit, source_start: 12,
     reference_frame: 24}
  suite_long_photo_orbit_light: {frames: 270, size: 256, seed: 115, smoke: light, background: photo, camera: orbit}
  suite_long_photo_handheld_light: {frames: 270, size: 256, seed: 116, smoke: light, background: photo, camera: handheld}
