# Loaded by Snakemake itself as the workflow profile. Inputs up to this size are
# checksummed, so touching a file without changing its content reruns nothing
# (the default, 1 MB, is smaller than our HDF5 intermediates).
max-checksum-file-size: 10000000000
