rule ingest:
    """Decode the clip, keep frames.total frames, resize to the working size."""
    input:
        video=video_input,
    output:
        frames="results/{scene}/frames.h5",
        preview=report(
            "results/{scene}/frames.png", caption="../report/frames.rst", category="{scene}", subcategory="1 clean smoke"
        ),
    log:
        "logs/{scene}/ingest.log",
    cache: CACHING
    threads: 1
    resources:
        mem_mb=job_resource("ingest", "mem_mb"),
        runtime=job_resource("ingest", "runtime"),
    params:
        total=lambda w: scene(w)["frames"]["total"],
        source=lambda w: scene(w)["video"],
        settings=stage_settings("ingest"),
        code=script_digest("ingest"),
    script:
        "../scripts/ingest.py"
