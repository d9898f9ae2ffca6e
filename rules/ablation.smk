rule ablation:
    """The paper's cumulative ablation on one scene (needs `gt`): baseline, then each component added."""
    input:
        smoke=result("smoke.h5"),
        frames=result("frames.h5"),
        cameras=result("cameras.h5"),
        points=result("points.h5"),
        views=result("views.h5"),
        gt=gt_input,
    output:
        table="results/{scene}/ablation.md",
        json="results/{scene}/ablation.json",
    log:
        "logs/{scene}/ablation.log",
    threads: 1
    resources:
        mem_mb=job_resource("ablation", "mem_mb"),
        runtime=job_resource("ablation", "runtime"),
    params:
        physical=stage_settings("physical"),
        visual=stage_settings("visual"),
        train=lambda w: frame_counts(w)[0],
        total=lambda w: frame_counts(w)[1],
        code=script_digest("ablation"),
    script:
        "../scripts/ablation.py"
