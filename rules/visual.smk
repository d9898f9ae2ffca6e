rule visual:
    """Visual particles: grey Gaussians fitted per frame (input + generated views, FFT, pose perturbation), advected after."""
    input:
        unpack(views_input),
        smoke=result("smoke.h5"),
        frames=result("frames.h5"),
        cameras=result("cameras.h5"),
        points=result("points.h5"),
        physical=result("physical.h5"),
    output:
        visual="results/{scene}/visual.h5",
        preview="results/{scene}/visual.png",
    log:
        "logs/{scene}/visual.log",
    cache: CACHING
    threads: 1
    params:
        settings=stage_settings("visual"),
        switches=config["ablation"],
        train=lambda w: frame_counts(w)[0],
        total=lambda w: frame_counts(w)[1],
        code=script_digest("visual"),
    script:
        "../scripts/visual.py"
