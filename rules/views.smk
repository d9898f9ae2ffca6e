rule views:
    """SV4D-style multi-view supervision at azimuth offsets about the point cloud's centre."""
    input:
        unpack(views_generator_input),
        smoke=result("smoke.h5"),
        cameras=result("cameras.h5"),
        points=result("points.h5"),
    output:
        views="results/{scene}/views.h5",
        preview=report(
            "results/{scene}/views.png", caption="../report/views.rst", category="{scene}", subcategory="2 cameras and views"
        ),
    log:
        "logs/{scene}/views.log",
    cache: CACHING
    threads: 1
    resources:
        mem_mb=job_resource("views", "mem_mb"),
        runtime=job_resource("views", "runtime"),
    params:
        settings=stage_settings("views"),
        code=script_digest("views"),
    script:
        "../scripts/views.py"
