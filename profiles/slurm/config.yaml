# SLURM through snakemake-executor-plugin-slurm (pip install -e ".[slurm]"), on a file system the
# nodes share with the machine that runs snakemake:
#
#     snakemake --workflow-profile profiles/slurm --profile YOURS results/city/asset.h5
#
# Account and partition are yours: put them in your own profile (--profile YOURS names
# ~/.config/snakemake/YOURS/config.yaml), for example
#     default-resources: {slurm_account: mylab, slurm_partition: cpu}
# Every rule declares threads, mem_mb and runtime from the scene's size (rules/common.smk:
# job_resource); add `--config gpus=1` to ask a GPU for the stages that use one.
executor: slurm
jobs: 50
latency-wait: 60
retries: 1  # a job killed for its memory or time is resubmitted once, asking for twice as much
# the workflow profile's settings (profiles/default: this profile replaces it)
max-checksum-file-size: 10000000000
rerun-triggers: [mtime, params, input, software-env]
