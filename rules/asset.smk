rule asset:
    """The ready-to-use asset: cameras, visual and physical particles, density and velocity grids (docs/asset.md)."""
    input:
        visual=result("visual.h5"),
        physical=result("physical.h5"),
        cameras=result("cameras.h5"),
    output:
        asset="results/{scene}/asset.h5",
        preview=report("results/{scene}/asset.png", caption="../report/asset.rst", category="{scene}", subcategory="4 asset"),
    log:
        "logs/{scene}/asset.log",
    cache: CACHING
    threads: 2
    resources:
        mem_mb=job_resource("asset", "mem_mb"),
        runtime=job_resource("asset", "runtime"),
    params:
        settings=stage_settings("asset"),
        train=lambda w: frame_counts(w)[0],
        total=lambda w: frame_counts(w)[1],
        code=script_digest("asset"),
    script:
        "../scripts/asset.py"
