"""Generated views against the ground truth's density rendered at the same cameras (the evaluate_views stage).

The estimated world is mapped to the ground truth's by one similarity (Umeyama on the camera
centres); each view camera is mapped through it, the GT density of its frame is rendered there
(shading fitted on the input view), and the views and the baseline (the extracted input frame
reused unchanged) are scored per offset. Pure numpy / torch.
"""

from collections.abc import Callable

import numpy as np

from wildsmoke.core.geometry import scale_intrinsics, umeyama
from wildsmoke.render.volume import fit_shading, render_density
from wildsmoke.views.scores import view_scores


def evaluate_views(
    images: np.ndarray,
    alpha: np.ndarray,
    view_c2w: np.ndarray,
    offsets: tuple[float, ...],
    c2w: np.ndarray,
    smoke: np.ndarray,
    smoke_alpha: np.ndarray,
    gt: dict[str, np.ndarray],
    frames: np.ndarray,
    progress: Callable[[int], object] | None = None,
) -> tuple[dict, str]:
    """Scores per offset of the views and of the reused input frame, and a line on the alignment.

    images, alpha (T,V,H,W) and view_c2w (T,V,4,4) the views; c2w (T,4,4) the estimated input
    cameras; smoke, smoke_alpha (T,H,W) the extracted smoke; gt: ``c2w``, ``density``,
    ``grid_lo``, ``voxel``, ``sigma_scale``, ``video``, ``K``, ``smoke_input`` of gt.npz;
    frames: the frames scored. ``progress(1)`` after each GT view rendered.
    """
    count, height, width = images.shape[1:]
    gt_c2w, density = gt["c2w"], gt["density"].astype(np.float32)
    grid_lo, voxel, sigma_scale = gt["grid_lo"], float(gt["voxel"]), float(gt["sigma_scale"])
    gt_height, gt_width = gt["video"].shape[1:3]
    gt_k = scale_intrinsics(gt["K"].astype(np.float64), (gt_height, gt_width), (height, width))
    scale, rotation, translation = umeyama(c2w[:, :3, 3], gt_c2w[:, :3, 3])

    def to_gt(pose: np.ndarray) -> np.ndarray:
        """A camera of the estimated world in the GT world (rotation and centre; scale moves only the centre)."""
        mapped = np.eye(4)
        mapped[:3, :3] = rotation @ pose[:3, :3]
        mapped[:3, 3] = scale * rotation @ pose[:3, 3] + translation
        return mapped

    key, key_alpha = zip(
        *[
            render_density(density[t], grid_lo, voxel, sigma_scale, gt_c2w[t], gt_k, height, width, light=1.0, ambient=0.0)
            for t in frames
        ]
    )
    light, ambient = fit_shading(np.stack(key), np.stack(key_alpha), gt["smoke_input"].astype(np.float32)[frames])
    truth = np.zeros((len(frames), count, height, width), np.float32)
    truth_alpha = np.zeros_like(truth)
    for i, t in enumerate(frames):
        for v in range(count):
            truth[i, v], truth_alpha[i, v] = render_density(
                density[t], grid_lo, voxel, sigma_scale, to_gt(view_c2w[t, v]), gt_k, height, width, light=light, ambient=ambient
            )
            if progress is not None:
                progress(1)
    reused = np.repeat(smoke[frames][:, None], count, axis=1)
    reused_alpha = np.repeat(smoke_alpha[frames][:, None], count, axis=1)
    metrics = {
        "views": view_scores(images[frames], alpha[frames], truth, truth_alpha, offsets),
        "input_frame_reused": view_scores(reused, reused_alpha, truth, truth_alpha, offsets),
        "frames_scored": frames.tolist(),
    }
    return metrics, f"GT shading: light {light:.3f}, ambient {ambient:.3f}; alignment scale {scale:.4g}"
