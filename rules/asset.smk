rule asset:
    """The ready-to-use asset: cameras, visual and physical particles, density and velocity grids (docs/asset.md)."""
    input:
        visual=result("visual.h5"),
        physical=result("physical.h5"),
        cameras=result("cameras.h5"),
    output:
        asset="results/{scene}/asset.h5",
        preview="results/{scene}/asset.png",
    params:
        settings=config["asset"],
        train=lambda w: frame_counts(w)[0],
        total=lambda w: frame_counts(w)[1],
        code=script_digest("asset"),
    log:
        "logs/{scene}/asset.log",
    benchmark:
        "benchmarks/{scene}/asset.tsv"
    threads: 1
    cache: CACHING
    script:
        "../scripts/asset.py"
