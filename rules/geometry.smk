rule geometry:
    """Read and check DUSt3R's export once: its cameras at the working size, each pixel's depth, the pointmaps (DUSt3R scenes)."""
    input:
        dust3r=dust3r_input,
        frames=result("frames.h5"),
    output:
        geometry="results/{scene}/geometry.h5",
    log:
        "logs/{scene}/geometry.log",
    cache: CACHING
    threads: 1
    resources:
        mem_mb=job_resource("geometry", "mem_mb"),
        runtime=job_resource("geometry", "runtime"),
    params:
        settings=stage_settings("geometry"),
        code=script_digest("geometry"),
    script:
        "../scripts/geometry.py"
