rule evaluate_extraction:
    """Extraction against ground truth: mask IoU, opacity, smoke and background PSNR."""
    input:
        unpack(extract_input),
        smoke=result("smoke.h5"),
        gt=gt_input,
    output:
        metrics="results/{scene}/extraction_metrics.json",
    params:
        settings=config["evaluate"],
        reference_frame=annotated_frame,
        code=script_digest("evaluate_extraction"),
    log:
        "logs/{scene}/evaluate_extraction.log",
    benchmark:
        "benchmarks/{scene}/evaluate_extraction.tsv"
    threads: 1
    script:
        "../scripts/evaluate_extraction.py"


rule evaluate:
    """Renders along the input path and from frame 0's camera; reconstruction, novel-view and future scores."""
    input:
        unpack(evaluate_input),
        asset=result("asset.h5"),
        smoke=result("smoke.h5"),
        frames=result("frames.h5"),
    output:
        predictions="results/{scene}/predictions.h5",
        metrics="results/{scene}/metrics.json",
        input_movie="results/{scene}/input_view.mp4",
        novel_movie="results/{scene}/novel_view.mp4",
    params:
        code=script_digest("evaluate"),
    log:
        "logs/{scene}/evaluate.log",
    benchmark:
        "benchmarks/{scene}/evaluate.tsv"
    threads: 1
    script:
        "../scripts/evaluate.py"
