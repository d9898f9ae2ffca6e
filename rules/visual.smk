rule visual:
    """Visual particles: grey Gaussians fitted per frame (input + generated views, FFT, pose perturbation), advected after."""
    input:
        unpack(views_input),
        smoke=result("smoke.h5"),
        frames=result("frames.h5"),
        cameras=result("cameras.h5"),
        points=result("points.h5"),
        physical=result("physical.h5"),
    output:
        visual="results/{scene}/visual.h5",
        preview=report(
            "results/{scene}/visual.png", caption="../report/visual.rst", category="{scene}", subcategory="3 particles"
        ),
    log:
        "logs/{scene}/visual.log",
    cache: CACHING
    threads: 2  # the same bits on any number (wildsmoke/io/runlog.py set_threads); Snakemake caps it at --cores
    resources:
        mem_mb=job_resource("visual", "mem_mb"),
        runtime=job_resource("visual", "runtime"),
        gpu=GPUS,
    params:
        settings=stage_settings("visual"),
        switches=config["ablation"],
        train=lambda w: frame_counts(w)[0],
        total=lambda w: frame_counts(w)[1],
        code=script_digest("visual"),
    script:
        "../scripts/visual.py"
