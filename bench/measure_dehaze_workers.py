"""The dehaze stage's network pass on the CPU with 1 and 2 workers (recover_background's ``workers``): seconds a frame,
peak memory, and whether the backgrounds have the same bits (issue 27, item 4: the pass is a real clip's top cost).

    python bench/measure_dehaze_workers.py results/clip_f270_s512 --frames 32

Each worker count runs in a fresh process (its own peak resident memory) on the scene's first ``--frames`` frames with
smoke, through the stage's fine-tuned network (``dehaze/model.pt``). Prints a JSON line per run.
"""

import argparse
import json
import resource
import subprocess
import sys
import time

import numpy as np
import torch

from wildsmoke.clean.dehaze.fine_tuning import DehazeConfig, recover_background
from wildsmoke.clean.dehaze.network import dehazeformer_t
from wildsmoke.io.h5 import read_h5


def run(scene: str, frames_count: int, workers: int, out: str) -> dict:
    (frames,) = read_h5(f"{scene}/frames.h5", "frames")
    (masks,) = read_h5(f"{scene}/masks.h5", "masks")
    todo = np.flatnonzero(masks.max(axis=(1, 2)) > 0.0)[:frames_count]
    model = dehazeformer_t()
    model.load_state_dict(torch.load(f"{scene}/dehaze/model.pt", weights_only=False)["state_dict"])
    torch.set_num_threads(workers)  # as the stage's set_threads leaves it: the rule's threads
    began = time.perf_counter()
    background = recover_background(model, frames[todo], masks[todo], DehazeConfig(), "cpu", workers=workers)
    seconds = time.perf_counter() - began
    np.save(out, background)
    peak_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return {
        "workers": workers,
        "frames": len(todo),
        "size": list(frames.shape[1:3]),
        "s": round(seconds, 2),
        "s_per_frame": round(seconds / max(len(todo), 1), 3),
        "peak_mib": round(peak_mib, 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scene", help="a results folder with frames.h5, masks.h5 and dehaze/model.pt")
    parser.add_argument("--frames", type=int, default=32)
    parser.add_argument("--workers", type=int, help="run one worker count here (the driver's child)")
    parser.add_argument("--out", default="/tmp/dehaze_workers")
    args = parser.parse_args()
    if args.workers is not None:
        print(json.dumps(run(args.scene, args.frames, args.workers, f"{args.out}_{args.workers}.npy")))
        return
    for workers in (1, 2):
        command = [sys.executable, __file__, args.scene, "--frames", str(args.frames), "--workers", str(workers)]
        subprocess.run(command + ["--out", args.out], check=True)
    same = np.array_equal(np.load(f"{args.out}_1.npy"), np.load(f"{args.out}_2.npy"))
    print(json.dumps({"same_bits": same}))


if __name__ == "__main__":
    main()
