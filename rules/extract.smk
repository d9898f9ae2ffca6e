rule extract:
    """Clean smoke: invert the haze model (light; dense against the background other frames reveal)."""
    input:
        unpack(extract_input),
    output:
        smoke="results/{scene}/smoke.h5",
        preview=report(
            "results/{scene}/smoke.png", caption="../report/smoke.rst", category="{scene}", subcategory="1 clean smoke"
        ),
    log:
        "logs/{scene}/extract.log",
    cache: CACHING
    threads: 2  # the depth reveal takes two frames at once (the same bits on any number)
    resources:
        mem_mb=job_resource("extract", "mem_mb"),
        runtime=job_resource("extract", "runtime"),
    params:
        settings=stage_settings("extract"),
        code=script_digest("extract"),
    script:
        "../scripts/extract.py"
