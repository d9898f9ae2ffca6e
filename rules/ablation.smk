rule ablation:
    """The paper's cumulative ablation on one scene (needs `gt`): baseline, then each component added."""
    input:
        smoke="results/{scene}/smoke.h5",
        frames="results/{scene}/frames.h5",
        cameras="results/{scene}/cameras.h5",
        points="results/{scene}/points.h5",
        views="results/{scene}/views.h5",
        gt=gt_input,
    output:
        table="results/{scene}/ablation.md",
        json="results/{scene}/ablation.json",
    params:
        physical=config["physical"],
        visual=config["visual"],
        train=lambda w: frame_counts(w)[0],
        total=lambda w: frame_counts(w)[1],
        code=script_digest("ablation"),
    log:
        "logs/{scene}/ablation.log",
    benchmark:
        "benchmarks/{scene}/ablation.tsv"
    threads: 1
    script:
        "../scripts/ablation.py"
