rule evaluate_extraction:
    """Extraction against ground truth: mask IoU, opacity, smoke and background PSNR."""
    input:
        unpack(extract_input),
        smoke="results/{scene}/smoke.h5",
        gt=gt_input,
    output:
        metrics="results/{scene}/extraction_metrics.json",
    params:
        settings=config["evaluate"],
        code=script_digest("evaluate_extraction"),
    log:
        "logs/{scene}/evaluate_extraction.log",
    benchmark:
        "benchmarks/{scene}/evaluate_extraction.tsv"
    threads: 1
    script:
        "../scripts/evaluate_extraction.py"
