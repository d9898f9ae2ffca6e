rule extract:
    """Clean smoke: invert the haze model (light; dense against the background other frames reveal)."""
    input:
        unpack(extract_input),
    output:
        smoke="results/{scene}/smoke.h5",
        preview="results/{scene}/smoke.png",
    log:
        "logs/{scene}/extract.log",
    cache: CACHING
    threads: 1
    params:
        settings=stage_settings("extract"),
        code=script_digest("extract"),
    script:
        "../scripts/extract.py"
