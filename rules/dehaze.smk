rule dehaze:
    """Light smoke: atmospheric light, per-video DehazeFormer fine-tuning, clean background."""
    input:
        unpack(dehaze_weights_input),
        frames=result("frames.h5"),
        masks=result("masks.h5"),
        cameras=result("cameras.h5"),
    output:
        model="results/{scene}/dehaze/model.pt",
        background="results/{scene}/background.h5",
        preview=report(
            "results/{scene}/background.png", caption="../report/background.rst", category="{scene}", subcategory="1 clean smoke"
        ),
        curve=report(
            "results/{scene}/dehaze/loss.png",
            caption="../report/dehaze_loss.rst",
            category="{scene}",
            subcategory="1 clean smoke",
        ),
    log:
        "logs/{scene}/dehaze.log",
    cache: CACHING
    threads: 2  # the network pass runs two batches at once and the depth reveal two frames (fine-tuning: one thread)
    resources:
        mem_mb=job_resource("dehaze", "mem_mb"),
        runtime=job_resource("dehaze", "runtime"),
        gpu=GPUS,
    params:
        settings=lambda w: {k: v for k, v in settings_of(w, "dehaze").items() if k != "weights"},
        code=script_digest("dehaze"),
    script:
        "../scripts/dehaze.py"
