# wildsmoke: one video of smoke in, a dynamic 3D smoke asset out (see README.md).
from snakemake.utils import min_version

min_version("9.0")


configfile: "config.yaml"


report: "report/workflow.rst"


include: "rules/common.smk"
include: "rules/ingest.smk"
include: "rules/annotate.smk"
include: "rules/geometry.smk"
include: "rules/masks.smk"
include: "rules/cameras.smk"
include: "rules/dehaze.smk"
include: "rules/extract.smk"
include: "rules/views.smk"
include: "rules/physical.smk"
include: "rules/visual.smk"
include: "rules/asset.smk"
include: "rules/evaluate.smk"
include: "rules/ablation.smk"
include: "rules/simulate.smk"
include: "rules/export.smk"
include: "rules/suite.smk"
include: "rules/prior.smk"


rule all:
    """The asset, its evaluation and its export (with every scenario simulated) for every scene; stage metrics where it has ground truth."""
    default_target: True
    input:
        expand("results/{scene}/asset.h5", scene=SCENES),
        expand("results/{scene}/metrics.json", scene=SCENES),
        expand("results/{scene}/export.done", scene=SCENES),
        expand("results/{scene}/cost.md", scene=SCENES),
        [
            f"results/{name}/{kind}_metrics.json"
            for name, s in SCENES.items()
            if s.get("gt")
            for kind in ("extraction", "camera", "view")
        ],
