# Loaded by Snakemake itself as the workflow profile. Inputs up to this size are
# checksummed, so touching a file without changing its content reruns nothing
# (the default, 1 MB, is smaller than our HDF5 intermediates).
max-checksum-file-size: 10000000000
# Every rule's params carry a content digest of its script and the library code that script
# imports (rules/common.smk: script_digest), so Snakemake's own "code" trigger, which for
# script rules compares the script's mtime, is left out: a checkout or copy that keeps the
# code's content (new mtimes) reruns nothing, an edit reruns what uses it.
rerun-triggers: [mtime, params, input, software-env]
