rule cameras:
    """Cameras (the geometry stage's DUSt3R import, calibrated transforms, or built-in SfM) and initial smoke points."""
    input:
        unpack(camera_inputs),
        frames=result("frames.h5"),
        masks=result("masks.h5"),
    output:
        cameras="results/{scene}/cameras.h5",
        points="results/{scene}/points.h5",
        preview=report(
            "results/{scene}/cameras.png", caption="../report/cameras.rst", category="{scene}", subcategory="2 cameras and views"
        ),
    log:
        "logs/{scene}/cameras.log",
    cache: CACHING
    threads: mapping_threads
    resources:
        mem_mb=job_resource(camera_cost, "mem_mb"),
        runtime=job_resource(camera_cost, "runtime"),
    params:
        backend=camera_backend,
        video_name=transforms_video_name,
        settings=lambda w: backend_settings(camera_backend(w), settings_of(w, "cameras")),  # only what its backend reads
        code=cameras_digest,
    script:
        "../scripts/cameras.py"
