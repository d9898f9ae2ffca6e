# The synthetic development scenes of ../shared/data (ground truth and DUSt3R alignments), for
# benchmarks: snakemake --cores 2 results/dev_light/metrics.json --configfile config.yaml bench/dev.yaml
scenes:
  dev_light:
    video: ../shared/data/dev_light/video.mp4
    reference_mask: ../shared/data/dev_light/reference_mask.png
    smoke: auto
    frames: {total: 64, train: 56}
    dust3r: ../shared/data/dev_light/dust3r.npz
    gt: ../shared/data/dev_light/gt.npz
  dev_dense:
    video: ../shared/data/dev_dense/video.mp4
    reference_mask: ../shared/data/dev_dense/reference_mask.png
    smoke: auto
    frames: {total: 64, train: 56}
    dust3r: ../shared/data/dev_dense/dust3r.npz
    gt: ../shared/data/dev_dense/gt.npz
