checkpoint masks:
    """Propagate the reference mask to every frame (completed by the geometry stage's depth; or import masks), smooth, decide smoke type.

    A checkpoint: for `smoke: auto` the smoke type it stores decides whether dehaze runs.
    """
    input:
        unpack(mask_inputs),
        frames=result("frames.h5"),
        reference=result("reference_mask.png"),
    output:
        masks="results/{scene}/masks.h5",
        preview=report(
            "results/{scene}/masks.png", caption="../report/masks.rst", category="{scene}", subcategory="1 clean smoke"
        ),
    log:
        "logs/{scene}/masks.log",
    cache: CACHING
    threads: 2
    resources:
        mem_mb=job_resource("masks", "mem_mb"),
        runtime=job_resource("masks", "runtime"),
    params:
        smoke=lambda w: scene(w)["smoke"],
        reference_frame=annotated_frame,
        settings=stage_settings("masks"),
        code=script_digest("masks"),
    script:
        "../scripts/masks.py"
