rule prior_data:
    """Training pairs for the view prior: plumes simulated and rendered by the project itself (config `prior`)."""
    output:
        data="results/prior/prior_data.h5",
        preview=report("results/prior/prior_data.png", caption="../report/prior_data.rst", category="prior"),
    log:
        "logs/prior/prior_data.log",
    threads: 1
    resources:
        mem_mb=job_resource("prior_data", "mem_mb"),
        runtime=job_resource("prior_data", "runtime"),
    params:
        settings=config["prior"],
        code=script_digest("prior_data"),
    script:
        "../scripts/prior_data.py"
