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


rule prior_model:
    """The view prior trained on those pairs (config `prior_model`); wildsmoke/views/weights/ ships its output."""
    input:
        data="results/prior/prior_data.h5",
    output:
        weights="results/prior/view_prior.pt",
        scores="results/prior/view_prior.json",
        curve=report("results/prior/view_prior_loss.png", caption="../report/view_prior.rst", category="prior"),
    log:
        "logs/prior/prior_model.log",
    threads: 2
    resources:
        mem_mb=job_resource("prior_model", "mem_mb"),
        runtime=job_resource("prior_model", "runtime"),
    params:
        settings=config["prior_model"],
        code=script_digest("prior_model"),
    script:
        "../scripts/prior_model.py"
