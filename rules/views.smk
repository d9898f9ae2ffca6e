rule views:
    """SV4D-style multi-view supervision at azimuth offsets about the point cloud's centre."""
    input:
        unpack(views_import_input),
        smoke=result("smoke.h5"),
        cameras=result("cameras.h5"),
        points=result("points.h5"),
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


rule evaluate_views:
    """Novel views against the GT density rendered at the same cameras, per offset."""
    input:
        views=result("views.h5"),
        cameras=result("cameras.h5"),
        smoke=result("smoke.h5"),
        gt=gt_input,
    output:
        metrics="results/{scene}/view_metrics.json",
    params:
        frame_stride=config["evaluate"]["view_frame_stride"],
        code=script_digest("evaluate_views"),
    log:
        "logs/{scene}/evaluate_views.log",
    benchmark:
        "benchmarks/{scene}/evaluate_views.tsv"
    threads: 1
    script:
        "../scripts/evaluate_views.py"
