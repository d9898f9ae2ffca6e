"""The built-in view generator on the view prior's training data: PSNR of its views against the rendered truth.

Usage: python bench/measure_prior_baseline.py results/prior/prior_data.h5 > bench/results/prior_baseline.md
(the dataset from `snakemake --cores 1 results/prior/prior_data.h5`). Scores the radiance on black and
the opacity, per offset, over every sample: the number a learned prior has to beat on scenes the
project makes, before any scored scene is looked at.
"""

import dataclasses
import subprocess
import sys
import time

import numpy as np

from wildsmoke.core.metrics import psnr
from wildsmoke.io.h5 import read_h5
from wildsmoke.io.runlog import machine
from wildsmoke.views.prior_data import PriorSamples, builtin_views

path = sys.argv[1]
names = [field.name for field in dataclasses.fields(PriorSamples)]
samples = PriorSamples(**dict(zip(names, read_h5(path, *names))))
start = time.perf_counter()
smoke, alpha = builtin_views(samples)
seconds = time.perf_counter() - start
commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
print("# The built-in view generator on the view prior's training data\n")
print(f"Commit {commit}; `python bench/measure_prior_baseline.py {path}`; machine: {machine()}.")
print(f"{len(samples.plume)} samples at {samples.view_smoke.shape[-1]} px; the built-in took {seconds:.1f} s for all views.\n")
print("| offset deg | radiance PSNR dB | opacity PSNR dB | radiance PSNR, input frame held |")
print("|---|---|---|---|")
held = samples.input_smoke[:, 1].astype(np.float64)
for v, offset in enumerate(samples.offsets):
    truth_smoke, truth_alpha = samples.view_smoke[:, v].astype(np.float64), samples.view_alpha[:, v].astype(np.float64)
    scores = psnr(smoke[:, v], truth_smoke), psnr(alpha[:, v], truth_alpha), psnr(held, truth_smoke)
    print(f"| {offset:+.0f} | " + " | ".join(f"{score:.2f}" for score in scores) + " |")
scores = psnr(smoke, samples.view_smoke.astype(np.float64)), psnr(alpha, samples.view_alpha.astype(np.float64))
print("| all | " + " | ".join(f"{score:.2f}" for score in scores) + " | |")
