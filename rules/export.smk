rule export:
    """Files for DCC tools: OpenVDB sequences of the reconstruction and of every scenario, PLY splats per frame."""
    input:
        unpack(simulation_outputs),
        asset=result("asset.h5"),
    output:
        done="results/{scene}/export.done",
        vdb=directory("results/{scene}/vdb"),
        ply=directory("results/{scene}/ply"),
    log:
        "logs/{scene}/export.log",
    threads: 1
    params:
        code=script_digest("export"),
    script:
        "../scripts/export.py"
