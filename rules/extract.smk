rule extract:
    """Clean smoke: invert the haze model (light) or mask the frame (dense)."""
    input:
        unpack(extract_input),
    output:
        smoke="results/{scene}/smoke.h5",
        preview="results/{scene}/smoke.png",
    params:
        settings=config["extract"],
        code=script_digest("extract"),
    log:
        "logs/{scene}/extract.log",
    benchmark:
        "benchmarks/{scene}/extract.tsv"
    threads: 1
    cache: CACHING
    script:
        "../scripts/extract.py"
