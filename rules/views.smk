rule views:
    """SV4D-style multi-view supervision at azimuth offsets about the point cloud's centre."""
    input:
        unpack(views_import_input),
        smoke="results/{scene}/smoke.h5",
        cameras="results/{scene}/cameras.h5",
        points="results/{scene}/points.h5",
    output:
        views="results/{scene}/views.h5",
        preview="results/{scene}/views.png",
    params:
        settings=config["views"],
        code=script_digest("views"),
    log:
        "logs/{scene}/views.log",
    benchmark:
        "benchmarks/{scene}/views.tsv"
    threads: 1
    cache: CACHING
    script:
        "../scripts/views.py"
