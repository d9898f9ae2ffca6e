rule asset:
    """The ready-to-use asset: cameras, visual and physical particles, density and velocity grids (docs/asset.md)."""
    input:
        visual=result("visual.h5"),
        physical=result("physical.h5"),
        cameras=result("cameras.h5"),
    output:
        asset="results/{scene}/asset.h5",
        preview="results/{scene}/asset.png",
    log:
        "logs/{scene}/asset.log",
    cache: CACHING
    threads: 1
    params:
        settings=stage_settings("asset"),
        train=lambda w: frame_counts(w)[0],
        total=lambda w: frame_counts(w)[1],
        code=script_digest("asset"),
    script:
        "../scripts/asset.py"
