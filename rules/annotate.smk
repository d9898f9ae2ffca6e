rule annotate:
    """The reference mask of the reference frame: the given PNG, or GrabCut from the scene's box."""
    input:
        unpack(reference_input),
        frames=result("frames.h5"),
    output:
        mask="results/{scene}/reference_mask.png",
        preview=report(
            "results/{scene}/reference_overlay.png",
            caption="../report/reference_overlay.rst",
            category="{scene}",
            subcategory="1 clean smoke",
        ),
    log:
        "logs/{scene}/annotate.log",
    cache: CACHING
    threads: 1
    resources:
        mem_mb=job_resource("annotate", "mem_mb"),
        runtime=job_resource("annotate", "runtime"),
    params:
        box=lambda w: scene(w).get("box"),
        reference_frame=annotated_frame,
        settings=stage_settings("annotate"),
        code=script_digest("annotate"),
    script:
        "../scripts/annotate.py"
