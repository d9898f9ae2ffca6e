# The scene suite (bench/suite.yaml, config `suite`): synthetic scenes with full ground truth, and
# the report of every stage's figures over them.


rule synthesize:
    """A synthetic scene from the suite's settings: video, ground truth, DUSt3R-like alignment, reference mask."""
    output:
        video=SUITE_FILE.format(name="{name}", file="video.mp4"),
        gt=SUITE_FILE.format(name="{name}", file="gt.npz"),
        dust3r=SUITE_FILE.format(name="{name}", file="dust3r.npz"),
        reference_mask=SUITE_FILE.format(name="{name}", file="reference_mask.png"),
        scene=SUITE_FILE.format(name="{name}", file="scene.yaml"),
    log:
        "logs/synthetic/{name}/synthesize.log",
    threads: 1
    resources:
        mem_mb=job_resource("synthesize", "mem_mb"),
        runtime=job_resource("synthesize", "runtime"),
    params:
        settings=lambda w: synthetic_spec(SUITE[w.name]),
        frames=lambda w: (SUITE[w.name]["frames"], train_frames(SUITE[w.name]["frames"])),
        code=script_digest("synthesize"),
    script:
        "../scripts/synthesize.py"


rule suite_report:
    """Every stage's figures on each suite scene, with the mean and the worst (the whole pipeline: hours)."""
    input:
        **suite_inputs(SUITE_STAGE_FILES),
    output:
        table="results/suite/suite.md",
        json="results/suite/suite.json",
    log:
        "logs/suite/suite_report.log",
    threads: 1
    resources:
        mem_mb=job_resource("suite_report", "mem_mb"),
        runtime=job_resource("suite_report", "runtime"),
    params:
        stages=list(SUITE_STAGE_FILES),
        scenes=list(SUITE),
        settings={name: synthetic_spec(entry) for name, entry in SUITE.items()},
        title="Scene suite: every stage",
        repo=workflow.basedir,
        code=script_digest("suite_report"),
    script:
        "../scripts/suite_report.py"


rule suite_extraction_report:
    """The extraction stages' figures on each suite scene (masks, dehaze, extract only), mean and worst."""
    input:
        **suite_inputs(["extraction"]),
    output:
        table="results/suite/extraction.md",
        json="results/suite/extraction.json",
    log:
        "logs/suite/suite_extraction_report.log",
    threads: 1
    resources:
        mem_mb=job_resource("suite_extraction_report", "mem_mb"),
        runtime=job_resource("suite_extraction_report", "runtime"),
    params:
        stages=["extraction"],
        scenes=list(SUITE),
        settings={name: synthetic_spec(entry) for name, entry in SUITE.items()},
        title="Scene suite: extraction",
        repo=workflow.basedir,
        code=script_digest("suite_report"),
    script:
        "../scripts/suite_report.py"


rule scaling:
    """How each stage's time and memory grow with frames and long side, over the suite's scenes (bench/scaling.yaml)."""
    input:
        costs=[f"results/{name}/cost.json" for name in SUITE],
    output:
        table="results/scaling/scaling.md",
        json="results/scaling/scaling.json",
        chart=report("results/scaling/scaling.png", caption="../report/scaling.rst", category="studies"),
    log:
        "logs/scaling/scaling.log",
    threads: 1
    resources:
        mem_mb=job_resource("scaling", "mem_mb"),
        runtime=job_resource("scaling", "runtime"),
    params:
        scenes=list(SUITE),
        sizes={name: {"frames": s["frames"], "size": s["size"]} for name, s in SUITE.items()},
        repo=workflow.basedir,
        code=script_digest("scaling"),
    script:
        "../scripts/scaling.py"


rule tradeoff:
    """Accuracy against time: every trade-off point's scene run through the workflow, its PSNR against its time (bench/tradeoff.yaml)."""
    input:
        costs=[f"results/{p['name']}/cost.json" for p in TRADEOFF],
        metrics=[f"results/{p['name']}/metrics.json" for p in TRADEOFF],
    output:
        table="results/tradeoff/tradeoff.md",
        csv="results/tradeoff/tradeoff.csv",
        json="results/tradeoff/tradeoff.json",
        chart=report("results/tradeoff/tradeoff.png", caption="../report/tradeoff.rst", category="studies"),
    log:
        "logs/tradeoff/tradeoff.log",
    threads: 1
    resources:
        mem_mb=job_resource("tradeoff", "mem_mb"),
        runtime=job_resource("tradeoff", "runtime"),
    params:
        points=TRADEOFF,
        settings={p["name"]: GIVEN.points.get(p["point"], {}) for p in TRADEOFF},
        repo=workflow.basedir,
        code=script_digest("tradeoff"),
    script:
        "../scripts/tradeoff.py"
