"""The depth reveal (reveal.reveal_by_depth) on 1 and 2 workers, under OpenCV on 1 and 2 threads: seconds a call
and whether the outputs have the same bits (issue 27, item 4: the fixed costs fast pays on dense smoke).

    python bench/measure_reveal_workers.py results/dev_dense --repeats 5

Reveals the hidden pixels of the extract stage's dense reveal (the scene's masks grown by ``dense_clean_margin_px``,
``dense_reveal_window`` frames each way), with the stage's torch and OpenCV threads set first (runlog.set_threads(2),
as a rule on two threads runs). The four settings alternate, ``--repeats`` times each. Prints a JSON line per setting.
"""

import argparse
import json
import time

import cv2
import numpy as np

from wildsmoke.clean.extract import ExtractConfig
from wildsmoke.clean.reveal import reveal_by_depth, smoke_free
from wildsmoke.io.h5 import read_depth_cameras, read_h5
from wildsmoke.io.runlog import set_threads

SETTINGS = ((1, 2), (2, 2), (1, 1), (2, 1))  # (workers, OpenCV threads)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scene", help="a results/{scene} folder with frames.h5, masks.h5 and a depth cameras.h5")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    set_threads(2)
    (frames,) = read_h5(f"{args.scene}/frames.h5", "frames")
    (masks,) = read_h5(f"{args.scene}/masks.h5", "masks")
    cameras = read_depth_cameras(f"{args.scene}/cameras.h5")
    config = ExtractConfig()
    clean = smoke_free(masks, config.dense_clean_margin_px)
    seconds = {setting: [] for setting in SETTINGS}
    outputs = {}
    for _ in range(args.repeats):
        for workers, opencv_threads in SETTINGS:
            cv2.setNumThreads(opencv_threads)
            start = time.perf_counter()
            outputs[workers, opencv_threads] = reveal_by_depth(
                frames, clean, *cameras, config.dense_reveal_window, workers=workers
            )
            seconds[workers, opencv_threads].append(time.perf_counter() - start)
    reference = outputs[SETTINGS[0]]
    for (workers, opencv_threads), times in seconds.items():
        same = all(np.array_equal(a, b) for a, b in zip(reference, outputs[workers, opencv_threads]))
        print(
            json.dumps(
                {
                    "workers": workers,
                    "opencv_threads": opencv_threads,
                    "min_s": round(min(times), 3),
                    "median_s": round(float(np.median(times)), 3),
                    "same_bits": same,
                    "frames": int(len(frames)),
                    "size": list(frames.shape[1:3]),
                }
            )
        )


if __name__ == "__main__":
    main()
