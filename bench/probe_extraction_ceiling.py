"""How well the per-pixel haze-model inversion can do on the scene suite, given the exact background.

    python bench/probe_extraction_ceiling.py [--out bench/results]

For each light-smoke suite scene whose ``results/{scene}/frames.h5`` exists, ``extract.light_smoke``
inverts the haze model against the ground-truth background, inside the ground-truth masks
(alpha > 0.03), with the smoke's true mean grey (radiance / opacity over the clip): once on the
frames the workflow decodes from ``video.mp4`` and once on the lossless frames of ``gt.npz``, at
colour priors 0.1 and 1 (the default), window 1 px (the default). The opacity PSNR is an upper
bound for what a better background or mask alone can give the extraction; the workflow's own
figure is in ``suite_extraction.md``. Writes ``suite_extraction_ceiling.md`` naming the commit,
the command and the machine.
"""

import argparse
import sys
from pathlib import Path

import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from wildsmoke.clean.extract import light_smoke  # noqa: E402
from wildsmoke.core.metrics import psnr  # noqa: E402
from wildsmoke.io.h5 import read_h5  # noqa: E402
from wildsmoke.io.provenance import measurement_origin  # noqa: E402

GT_ALPHA = 0.03  # evaluate_extraction's gt_alpha_threshold
PRIORS = (0.1, 1.0)
WINDOW_PX = 1.0
MIN_OPACITY_SUM = 1e-6  # the grey is radiance / opacity summed over the clip: a clip without smoke has none


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=REPO / "bench" / "results")
    args = parser.parse_args()
    suite = yaml.safe_load((REPO / "bench" / "suite.yaml").read_text())["suite"]
    rows = []
    for name, spec in suite.items():
        frames_path = REPO / "results" / name / "frames.h5"
        if spec["smoke"] != "light" or not frames_path.exists():
            continue
        gt = np.load(REPO / "results" / "synthetic" / name / "gt.npz")
        alpha = gt["alpha_input"].astype(np.float32)
        radiance = gt["smoke_input"].astype(np.float32)
        background = gt["background"].astype(np.float32) / 255.0
        lossless = gt["video"].astype(np.float32) / 255.0
        (decoded,) = read_h5(frames_path, "frames")
        if decoded.shape != lossless.shape:
            continue  # frames downscaled by ingest: not comparable pixel for pixel
        masks = (alpha > GT_ALPHA).astype(np.float32)
        grey = float(radiance.sum() / max(float(alpha.sum()), MIN_OPACITY_SUM))
        row = [name, f"{grey:.3f}", f"{psnr(decoded, lossless):.1f}"]
        for frames in (decoded, lossless):
            for prior in PRIORS:
                _, opacity = light_smoke(frames, background, grey, masks, prior, WINDOW_PX)
                row.append(f"{psnr(opacity, alpha):.2f}")
        rows.append(row)
    origin = measurement_origin(REPO)
    head = ["scene", "smoke grey", "video vs lossless dB"] + [
        f"opacity, {kind}, prior {p}" for kind in ("video", "lossless") for p in PRIORS
    ]
    lines = [
        "# The haze-model inversion with the exact background and masks (light suite scenes)",
        "",
        f"- commit: {origin['commit']}",
        "- command: python bench/probe_extraction_ceiling.py",
        f"- machine: {origin['machine']}",
        f"- date: {origin['date']}",
        f"- method: extract.light_smoke against gt background, inside gt alpha > {GT_ALPHA}, the true mean grey, "
        f"window {WINDOW_PX} px; opacity PSNR over the whole frame (as suite_extraction.md)",
        "",
        "| " + " | ".join(head) + " |",
        "|---|" + "---:|" * (len(head) - 1),
    ]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    text = "\n".join(lines) + "\n"
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "suite_extraction_ceiling.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
