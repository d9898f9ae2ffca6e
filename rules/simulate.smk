rule simulate:
    """Edit the asset by simulation: the scenario's effects on its density and velocity grids (wildsmoke/simulate/scenarios.py)."""
    input:
        asset=result("asset.h5"),
    output:
        simulation="results/{scene}/sim/{scenario}.h5",
        camera_video=report(
            "results/{scene}/sim/{scenario}.camera.mp4",
            caption="../report/simulation_movie.rst",
            category="{scene}",
            subcategory="5 simulation and export",
        ),
        top_video="results/{scene}/sim/{scenario}.top.mp4",
        preview=report(
            "results/{scene}/sim/{scenario}.png",
            caption="../report/simulation.rst",
            category="{scene}",
            subcategory="5 simulation and export",
        ),
    log:
        "logs/{scene}/simulate_{scenario}.log",
    cache: CACHING
    threads: 2
    resources:
        mem_mb=job_resource("simulate", "mem_mb"),
        runtime=job_resource("simulate", "runtime"),
        gpu=GPUS,
    params:
        scenario=scenario_settings,
        code=script_digest("simulate"),
    script:
        "../scripts/simulate.py"
