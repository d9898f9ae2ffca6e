# ScalarFlow (../shared/data/scalarflow, tests only, never shipped): reconstruct from train00
# alone with its calibrated camera; bench/measure_scalarflow.py scores the render at train02's
# camera. Frames are worked at 192 px on the long side (108 x 192) to fit the 2-core budget.
# snakemake --cores 2 results/scalarflow/metrics.json --configfile config.yaml bench/scalarflow.yaml
scenes:
  scalarflow:
    video: ../shared/data/scalarflow/train00.mp4
    box: [560, 1640, 770, 1919]
    smoke: dense
    frames: {total: 120, train: 107}
    transforms: ../shared/data/scalarflow/info.json
ingest:
  max_size: 192
cameras:
  # One static view cannot see depth: the smoke's depth in front of train00 (source units) is
  # where the rig's render_center (info.json) lies along its principal axis, 1.31.
  single_view_depth: 1.31
