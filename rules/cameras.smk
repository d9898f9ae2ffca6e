rule cameras:
    """Cameras (DUSt3R import, calibrated transforms, or built-in SfM) and initial smoke points."""
    input:
        unpack(camera_inputs),
        frames=result("frames.h5"),
        masks=result("masks.h5"),
    output:
        cameras="results/{scene}/cameras.h5",
        points="results/{scene}/points.h5",
        preview="results/{scene}/cameras.png",
    params:
        backend=camera_backend,
        video=lambda w: scene(w)["video"],
        settings=config["cameras"],
        code=script_digest("cameras"),
    log:
        "logs/{scene}/cameras.log",
    benchmark:
        "benchmarks/{scene}/cameras.tsv"
    threads: 1
    cache: CACHING
    script:
        "../scripts/cameras.py"


rule evaluate_cameras:
    """Cameras and points against ground truth, after a similarity fitted to the camera centres (the points also after one fitted to the whole poses)."""
    input:
        cameras=result("cameras.h5"),
        points=result("points.h5"),
        gt=gt_input,
    output:
        metrics="results/{scene}/camera_metrics.json",
    params:
        code=script_digest("evaluate_cameras"),
    log:
        "logs/{scene}/evaluate_cameras.log",
    benchmark:
        "benchmarks/{scene}/evaluate_cameras.tsv"
    threads: 1
    script:
        "../scripts/evaluate_cameras.py"
