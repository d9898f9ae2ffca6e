rule simulate:
    """Edit the asset by simulation: the scenario's effects on its density and velocity grids (wildsmoke/simulate/scenarios.py)."""
    input:
        asset=result("asset.h5"),
    output:
        simulation="results/{scene}/sim/{scenario}.h5",
        camera_video="results/{scene}/sim/{scenario}.camera.mp4",
        top_video="results/{scene}/sim/{scenario}.top.mp4",
        preview="results/{scene}/sim/{scenario}.png",
    log:
        "logs/{scene}/simulate_{scenario}.log",
    cache: CACHING
    threads: 2
    params:
        scenario=scenario_settings,
        code=script_digest("simulate"),
    script:
        "../scripts/simulate.py"
