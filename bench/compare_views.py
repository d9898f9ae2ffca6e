"""Two runs' view_metrics.json side by side: per offset, the views' radiance and opacity PSNR and the PSNR of their
frame-to-frame change (flicker), and the mean over offsets.

Usage: python bench/compare_views.py NAME=results/dev_light/view_metrics.json NAME2=other/view_metrics.json ...
"""

import json
import sys

import numpy as np

runs = [argument.split("=", 1) for argument in sys.argv[1:]]
metrics = {name: json.loads(open(path).read())["metrics"] for name, path in runs}
columns = ("smoke_psnr", "alpha_psnr", "smoke_change_psnr")
print("| run | backend | offset deg | " + " | ".join(f"{c} dB" for c in columns) + " |")
print("|---|---|---|" + "---|" * len(columns))
for name, measured in metrics.items():
    views = measured["views"]
    for offset, scores in views.items():
        print(f"| {name} | {measured['views_backend']} | {offset} | " + " | ".join(f"{scores[c]:.2f}" for c in columns) + " |")
    means = [float(np.mean([scores[c] for scores in views.values()])) for c in columns]
    print(f"| {name} | {measured['views_backend']} | mean | " + " | ".join(f"**{m:.2f}**" for m in means) + " |")
