"""Scores of the asset's renders (paper Sec. 4): reconstruction, novel view, future prediction.

Pure numpy; images (T,H,W) in [0,1]. PSNR and SSIM are the means over frames of the per-frame
values (as the paper's tables); beside each score, the PSNR of an all-black prediction gives
the scale (smoke is sparse: black already scores high).
"""

from collections.abc import Callable, Iterator, Sequence

import numpy as np

from wildsmoke.core.imaging import resize_stack
from wildsmoke.core.metrics import psnr, ssim


def score(prediction, target) -> dict:
    """Mean per-frame PSNR and SSIM of (T,H,W) stacks (arrays or :class:`Frames`), the black frame's PSNR, and the frame count."""
    if len(prediction) == 0:
        return {"frames": 0}
    black = np.zeros_like(target[0])
    return {
        "psnr": float(np.mean([psnr(p, t) for p, t in zip(prediction, target)])),
        "ssim": float(np.mean([ssim(p, t) for p, t in zip(prediction, target)])),
        "black_psnr": float(np.mean([psnr(black, t) for t in target])),
        "frames": int(len(prediction)),
    }


def composite(radiance: np.ndarray, alpha: np.ndarray, background: np.ndarray) -> np.ndarray:
    """Premultiplied grey smoke (..., H, W) over an RGB background (..., H, W, 3): ``L + (1 - a) B``."""
    return np.clip(radiance[..., None] + (1.0 - alpha[..., None]) * background, 0.0, 1.0)


class Frames(Sequence):
    """A (T, ...) stack made one frame at a time by ``frame(t)``: a movie or a score over it never holds the clip."""

    def __init__(self, count: int, frame: Callable[[int], np.ndarray]):
        self._count, self._frame = int(count), frame

    def __len__(self) -> int:
        return self._count

    def __iter__(self) -> Iterator[np.ndarray]:  # every frame: an IndexError inside frame(t) is an error, not the end
        return (self._frame(t) for t in range(self._count))

    def __getitem__(self, t: int) -> np.ndarray:
        if not -self._count <= t < self._count:
            raise IndexError(f"frame {t} of {self._count}")
        return self._frame(t % self._count)


def side_by_side(*stacks: np.ndarray) -> Frames:
    """Stacks (T,H,W) or (T,H,W,3) placed left to right: frames (H, sum W, 3), made as they are read."""

    lengths = [len(s) for s in stacks]
    if len(set(lengths)) != 1:
        raise ValueError(f"side_by_side: stacks of {lengths} frames; expected one length")

    def frame(t: int) -> np.ndarray:
        return np.concatenate([s[t] if s.ndim == 4 else np.repeat(s[t][..., None], 3, axis=-1) for s in stacks], axis=1)

    return Frames(lengths[0], frame)


PARTICLE_FIELDS = ("positions", "scales", "rotations", "opacities", "colors")


def render_predictions(
    frames: list[dict[str, np.ndarray]], c2w: np.ndarray, K: np.ndarray, width: int, height: int, on_frame=None
) -> dict[str, np.ndarray]:
    """Render every frame's visual particles at its own camera and at frame 0's camera.

    Returns predictions.h5's arrays: input_view, input_alpha, novel_view, novel_alpha (T,H,W).
    """
    import torch

    from wildsmoke.render.splat.tiles import render

    total = len(frames)
    out = {
        name: np.zeros((total, height, width), np.float32) for name in ("input_view", "input_alpha", "novel_view", "novel_alpha")
    }
    with torch.no_grad():
        for t, f in enumerate(frames):
            particles = [torch.as_tensor(np.asarray(f[k], np.float32)) for k in PARTICLE_FIELDS]
            cams = torch.as_tensor(np.stack([c2w[t], c2w[0]]), dtype=torch.float32)
            intr = torch.as_tensor(np.stack([K[t], K[0]]), dtype=torch.float32)
            image, alpha = render(*particles, cams, intr, width, height)
            out["input_view"][t], out["novel_view"][t] = image[0].numpy(), image[1].numpy()
            out["input_alpha"][t], out["novel_alpha"][t] = alpha[0].numpy(), alpha[1].numpy()
            if on_frame is not None:
                on_frame(t)
    return out


def gt_scores(predictions: dict[str, np.ndarray], smoke_input: np.ndarray, smoke_novel: np.ndarray, train: int) -> dict:
    """The paper's four scores against ground truth (T,H,W): reconstruction and novel view on the
    training frames, future prediction at the input and at the novel view on the rest."""
    past, future = slice(0, train), slice(train, len(smoke_input))
    return {
        "reconstruction": score(predictions["input_view"][past], smoke_input[past]),
        "novel_view": score(predictions["novel_view"][past], smoke_novel[past]),
        "future_input_view": score(predictions["input_view"][future], smoke_input[future]),
        "future_novel_view": score(predictions["novel_view"][future], smoke_novel[future]),
    }


def evaluate_predictions(
    outputs: dict[str, np.ndarray],
    smoke: np.ndarray,
    train: int,
    truth: dict[str, np.ndarray] | None = None,
    background: np.ndarray | None = None,
    video: np.ndarray | None = None,
) -> tuple[dict, dict[str, np.ndarray]]:
    """The evaluate stage's metrics and its two side-by-side movies ``{"input", "novel"}``.

    outputs: ``render_predictions``' (T,H,W) stacks; smoke (T,H,W) the extracted smoke; truth:
    the ground truth's ``smoke_input``, ``smoke_novel`` (T,h,w), resized to the working size
    here (None: the future is scored against the extracted smoke); background (T,H,W,3) and
    video (T,H,W,3): the composite over the recovered background is scored against the video.
    """
    total, height, width = outputs["input_view"].shape
    past, future = slice(0, train), slice(train, total)
    metrics = {
        "train_frames": train,
        "future_frames": total - train,
        "reconstruction_vs_extracted": score(outputs["input_view"][past], smoke[past]),
    }
    if truth is not None:
        truth = {k: resize_stack(v, (height, width)) for k, v in truth.items()}
        metrics.update(gt_scores(outputs, truth["smoke_input"], truth["smoke_novel"], train))
        movies = {
            "input": side_by_side(outputs["input_view"], truth["smoke_input"]),
            "novel": side_by_side(outputs["novel_view"], truth["smoke_novel"]),
        }
    else:
        metrics["future_input_vs_extracted"] = score(outputs["input_view"][future], smoke[future])
        movies = {"input": side_by_side(outputs["input_view"], smoke), "novel": side_by_side(outputs["novel_view"])}
    if background is not None and video is not None:
        radiance, alpha = outputs["input_view"], outputs["input_alpha"]
        if min(len(background), len(video)) < total:
            raise ValueError(f"evaluate: {len(background)} background and {len(video)} video frames; expected {total}")
        over = Frames(total, lambda t: composite(radiance[t], alpha[t], background[t]).mean(axis=-1))
        metrics["composite"] = score(over, Frames(total, lambda t: video[t].mean(axis=-1)))
    return metrics, movies
