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
    log:
        "logs/{scene}/views.log",
    cache: CACHING
    threads: 1
    params:
        settings=stage_settings("views"),
        code=script_digest("views"),
    script:
        "../scripts/views.py"
