rule physical:
    """Physical particles: PBF (taichi) fitted to the smoke per frame, learnable buoyancy, then the future."""
    input:
        unpack(views_input),
        smoke=result("smoke.h5"),
        frames=result("frames.h5"),
        cameras=result("cameras.h5"),
        points=result("points.h5"),
    output:
        physical="results/{scene}/physical.h5",
        preview=report(
            "results/{scene}/physical.png", caption="../report/physical.rst", category="{scene}", subcategory="3 particles"
        ),
    log:
        "logs/{scene}/physical.log",
    cache: CACHING
    threads: 2  # the same bits on any number (wildsmoke/io/runlog.py set_threads); Snakemake caps it at --cores
    resources:
        mem_mb=job_resource("physical", "mem_mb"),
        runtime=job_resource("physical", "runtime"),
        gpu=GPUS,
    params:
        settings=stage_settings("physical"),
        switches={k: config["ablation"][k] for k in PHYSICAL_SWITCHES},
        train=lambda w: frame_counts(w)[0],
        total=lambda w: frame_counts(w)[1],
        code=script_digest("physical"),
    script:
        "../scripts/physical.py"
