rule evaluate_extraction:
    """Extraction against ground truth: mask IoU, opacity, smoke and background PSNR."""
    input:
        unpack(extract_input),
        smoke=result("smoke.h5"),
        gt=gt_input,
    output:
        metrics="results/{scene}/extraction_metrics.json",
    log:
        "logs/{scene}/evaluate_extraction.log",
    threads: 1
    resources:
        mem_mb=job_resource("evaluate_extraction", "mem_mb"),
        runtime=job_resource("evaluate_extraction", "runtime"),
    params:
        gt_alpha_threshold=lambda w: settings_of(w, "evaluate")["gt_alpha_threshold"],
        reference_frame=annotated_frame,
        code=script_digest("evaluate_extraction"),
    script:
        "../scripts/evaluate_extraction.py"


rule evaluate_cameras:
    """Cameras and points against ground truth, after a similarity fitted to the camera centres (the points also after one fitted to the whole poses)."""
    input:
        cameras=result("cameras.h5"),
        points=result("points.h5"),
        gt=gt_input,
    output:
        metrics="results/{scene}/camera_metrics.json",
    log:
        "logs/{scene}/evaluate_cameras.log",
    threads: 1
    resources:
        mem_mb=job_resource("evaluate_cameras", "mem_mb"),
        runtime=job_resource("evaluate_cameras", "runtime"),
    params:
        code=script_digest("evaluate_cameras"),
    script:
        "../scripts/evaluate_cameras.py"


rule evaluate_views:
    """Novel views against the GT density rendered at the same cameras, per offset."""
    input:
        views=result("views.h5"),
        cameras=result("cameras.h5"),
        smoke=result("smoke.h5"),
        gt=gt_input,
    output:
        metrics="results/{scene}/view_metrics.json",
    log:
        "logs/{scene}/evaluate_views.log",
    threads: 1
    resources:
        mem_mb=job_resource("evaluate_views", "mem_mb"),
        runtime=job_resource("evaluate_views", "runtime"),
    params:
        frame_stride=lambda w: settings_of(w, "evaluate")["view_frame_stride"],
        code=script_digest("evaluate_views"),
    script:
        "../scripts/evaluate_views.py"


rule evaluate:
    """Renders along the input path and from frame 0's camera; reconstruction, novel-view and future scores."""
    input:
        unpack(evaluate_input),
        asset=result("asset.h5"),
        smoke=result("smoke.h5"),
        frames=result("frames.h5"),
    output:
        predictions="results/{scene}/predictions.h5",
        metrics=report("results/{scene}/metrics.json", caption="../report/metrics.rst", category="{scene}", subcategory="4 asset"),
        input_movie=report(
            "results/{scene}/input_view.mp4", caption="../report/input_movie.rst", category="{scene}", subcategory="4 asset"
        ),
        novel_movie=report(
            "results/{scene}/novel_view.mp4", caption="../report/novel_movie.rst", category="{scene}", subcategory="4 asset"
        ),
    log:
        "logs/{scene}/evaluate.log",
    threads: 1
    resources:
        mem_mb=job_resource("evaluate", "mem_mb"),
        runtime=job_resource("evaluate", "runtime"),
    params:
        code=script_digest("evaluate"),
    script:
        "../scripts/evaluate.py"


rule cost:
    """What each stage cost (wall and CPU time, threads, peak memory, machine) from the stage logs: a table and a chart.
    Its inputs are the scene's last products (every stage ran for them); the logs are read, not required: a deleted
    log is shown as not run instead of rerunning its stage."""
    input:
        export="results/{scene}/export.done",
        metrics="results/{scene}/metrics.json",
        masks="results/{scene}/masks.h5",  # the checkpoint that says, for `smoke: auto`, which stages ran
    output:
        table="results/{scene}/cost.md",
        json="results/{scene}/cost.json",
        chart=report("results/{scene}/cost.png", caption="../report/cost.rst", category="{scene}", subcategory="4 asset"),
    log:
        "logs/{scene}/cost.log",
    threads: 1
    resources:
        mem_mb=job_resource("cost", "mem_mb"),
        runtime=job_resource("cost", "runtime"),
    params:
        logs=stage_logs,
        job_keys=stage_keys,
        repo=workflow.basedir,
        code=script_digest("cost"),
    script:
        "../scripts/cost.py"
