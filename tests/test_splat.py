"""Gaussian splatting (wildsmoke.render.splat): the fast renderer against the dense float64 reference.

Scenes are made here: random Gaussians in a ball in front of OpenGL cameras that look at the
origin from about one world unit (the world unit of wildsmoke.cameras), 32x32 and 40x24 images
(partial 16-px tiles), two cameras per render.

Tolerances (fast float32 vs reference float64), and where they come from:
- IMAGE_ATOL = 2e-5: a pixel sums a few hundred float32 terms, each accurate to a few ulp
  (~2e-7); the observed maximum is ~1e-6. A Gaussian whose footprint (3-sigma ellipse, 1/255
  alpha, transmittance stop) flips between float32 and float64 at a pixel would show as an
  error >= 4e-3 (1/255 of an opacity); the fixed seeds below have none.
- GRAD_RTOL = 1e-4 on ||g_fast - g_ref|| / ||g_ref|| per input: float32 projection (conics from
  a 2x2 inverse) and compositing; the backward's T_k = T_{k+1} / (1 - alpha_k) loses ~1 ulp per
  step. Observed ~1e-6 to 2e-6.
"""

import math

import numpy as np
import pytest
import torch

from wildsmoke.core.geometry import project_gl
from wildsmoke.render.splat.projection import LOWPASS_PX2, NEAR, TRANSMITTANCE_THRESHOLD, project, quat_to_rotmat
from wildsmoke.render.splat.reference import render_reference
from wildsmoke.render.splat.tiles import render

IMAGE_ATOL = 2e-5
GRAD_RTOL = 1e-4
INPUTS = ("means", "scales", "quats", "opacities", "colors")


def look_at_gl(eye, target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0)) -> torch.Tensor:
    """OpenGL camera-to-world 4x4 at eye, its -z towards target."""
    eye, target, up = (np.asarray(v, float) for v in (eye, target, up))
    back = (eye - target) / np.linalg.norm(eye - target)
    right = np.cross(up, back)
    right /= np.linalg.norm(right)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = right, np.cross(back, right), back, eye
    return torch.tensor(m, dtype=torch.float32)


def intrinsics(width: int, height: int, cams: int, focal_scale: float = 1.1) -> torch.Tensor:
    f = focal_scale * max(width, height)
    k = torch.tensor([[f, 0.0, width / 2], [0.0, f, height / 2], [0.0, 0.0, 1.0]])
    return k.expand(cams, 3, 3).clone()


EYES = [(0.0, 0.1, 1.0), (0.75, 0.25, 0.65), (-0.7, -0.2, 0.75)]


def random_scene(n: int, width: int, height: int, cams: int = 2, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    means = (torch.rand(n, 3, generator=g) - 0.5) * 0.6
    scales = 0.01 * torch.exp(torch.rand(n, 3, generator=g) * math.log(4.0))  # 0.01-0.04 (1-6 px)
    quats = torch.randn(n, 4, generator=g)
    opacities = 0.02 + 0.6 * torch.rand(n, generator=g)
    colors = torch.rand(n, generator=g)
    c2w = torch.stack([look_at_gl(e) for e in EYES[:cams]])
    return (means, scales, quats, opacities, colors), c2w, intrinsics(width, height, cams)


def forward_backward(fn, gaussians, c2w, K, width, height, dtype, seed=1):
    """Image, alpha and the gradients of a random linear loss of both w.r.t. the 5 inputs."""
    leaves = [x.detach().to(dtype).requires_grad_(True) for x in gaussians]
    image, alpha = fn(*leaves, c2w.to(dtype), K.to(dtype), width, height)
    g = torch.Generator().manual_seed(seed)
    w_image, w_alpha = torch.randn(image.shape, generator=g), torch.randn(alpha.shape, generator=g)
    ((image * w_image.to(dtype)).sum() + (alpha * w_alpha.to(dtype)).sum()).backward()
    return image.detach(), alpha.detach(), [x.grad for x in leaves]


def assert_finite(*tensors):
    for t in tensors:
        assert t is not None and torch.isfinite(t).all(), t


# ---------------------------------------------------------------------------------------------
# Fast vs reference
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("n, width, height, seed", [(50, 32, 32, 1), (300, 32, 32, 0), (200, 40, 24, 3)])
def test_matches_reference(n, width, height, seed):
    gaussians, c2w, K = random_scene(n, width, height, seed=seed)
    image, alpha, grads = forward_backward(render, gaussians, c2w, K, width, height, torch.float32)
    ref_image, ref_alpha, ref_grads = forward_backward(render_reference, gaussians, c2w, K, width, height, torch.float64)
    assert image.dtype == alpha.dtype == torch.float32 and image.shape == (2, height, width)
    assert alpha.max() > 0.5  # the scene is not empty
    assert (image.double() - ref_image).abs().max() < IMAGE_ATOL
    assert (alpha.double() - ref_alpha).abs().max() < IMAGE_ATOL
    for name, g, ref in zip(INPUTS, grads, ref_grads):
        assert g.shape == ref.shape and g.dtype == torch.float32, name
        err = ((g.double() - ref).norm() / ref.norm()).item()
        assert err < GRAD_RTOL, (name, err)


def test_cameras_batch_like_single_renders():
    gaussians, c2w, K = random_scene(150, 32, 32, cams=3, seed=4)
    image, alpha = render(*gaussians, c2w, K, 32, 32)
    for c in range(3):
        one_image, one_alpha = render(*gaussians, c2w[c : c + 1], K[c : c + 1], 32, 32)
        assert torch.equal(one_image[0], image[c]) and torch.equal(one_alpha[0], alpha[c])


def test_deterministic():
    gaussians, c2w, K = random_scene(300, 32, 32, seed=0)
    first = forward_backward(render, gaussians, c2w, K, 32, 32, torch.float32)
    second = forward_backward(render, gaussians, c2w, K, 32, 32, torch.float32)
    for a, b in zip(first[:2] + tuple(first[2]), second[:2] + tuple(second[2])):
        assert torch.equal(a, b)


# ---------------------------------------------------------------------------------------------
# Known answers: conventions of wildsmoke.cameras
# ---------------------------------------------------------------------------------------------
def test_isotropic_gaussian_facing_the_camera():
    """Camera at the origin looking down -z, one isotropic Gaussian on its axis.

    The principal point (18.5, 14.5) is the centre of pixel (row 14, col 18): the peak is there,
    alpha = opacity, and one pixel away alpha = o exp(-1/2 / s2), s2 = (f sigma / depth)^2 + low-pass.
    """
    f, size, depth, sigma, opacity, colour = 40.0, 32, 2.0, 0.05, 0.8, 0.5
    gaussians = (
        torch.tensor([[0.0, 0.0, -depth]]),
        torch.full((1, 3), sigma),
        torch.tensor([[1.0, 0.0, 0.0, 0.0]]),
        torch.tensor([opacity]),
        torch.tensor([colour]),
    )
    K = torch.tensor([[[f, 0.0, 18.5], [0.0, f, 14.5], [0.0, 0.0, 1.0]]])
    image, alpha = render(*gaussians, torch.eye(4)[None], K, size, size)
    assert divmod(int(alpha[0].argmax()), size) == (14, 18)
    assert alpha[0, 14, 18].item() == pytest.approx(opacity, abs=1e-6)
    assert image[0, 14, 18].item() == pytest.approx(opacity * colour, abs=1e-6)
    s2 = (f * sigma / depth) ** 2 + LOWPASS_PX2
    for i, j in [(13, 18), (15, 18), (14, 17), (14, 19)]:
        assert alpha[0, i, j].item() == pytest.approx(opacity * math.exp(-0.5 / s2), rel=1e-5)
    assert alpha[0, 0, 0] == 0 and image.min() >= 0


def test_image_axes_follow_the_camera():
    """World +x (camera right) moves the Gaussian to higher columns, +y (camera up) to lower rows."""
    f, depth = 40.0, 2.0
    K = torch.tensor([[[f, 0.0, 16.0], [0.0, f, 16.0], [0.0, 0.0, 1.0]]])
    # u = f x / depth + cx = 22.5, v = cy - f y / depth = 11.5: the centre of pixel (row 11, col 22).
    mean = torch.tensor([[6.5 * depth / f, 4.5 * depth / f, -depth]])
    _, alpha = render(
        mean,
        torch.full((1, 3), 0.05),
        torch.tensor([[1.0, 0.0, 0.0, 0.0]]),
        torch.tensor([0.8]),
        torch.ones(1),
        torch.eye(4)[None],
        K,
        32,
        32,
    )
    assert divmod(int(alpha[0].argmax()), 32) == (11, 22)
    assert alpha[0, 11, 22].item() == pytest.approx(0.8, abs=1e-6)


def test_projection_matches_cameras_and_sampled_covariance():
    """2D means against project_gl; Sigma2D against projected samples of a small Gaussian."""
    c2w = look_at_gl((0.6, 0.3, 0.9))
    K = intrinsics(64, 48, 1)[0]
    mean = torch.tensor([0.05, -0.03, 0.02])
    scales = torch.tensor([0.004, 0.002, 0.001])
    quat = torch.tensor([0.9, 0.2, -0.3, 0.1])
    proj = project(mean[None].double(), scales[None].double(), quat[None].double(), c2w[None].double(), K[None].double(), 64, 48)
    uv, depth = project_gl(mean[None].numpy().astype(float), c2w.numpy().astype(float), K.numpy().astype(float))
    np.testing.assert_allclose(proj.means2d[0, 0].numpy(), uv[0], atol=1e-9)
    np.testing.assert_allclose(proj.depths[0, 0].item(), depth[0], atol=1e-12)

    rot = quat_to_rotmat(quat[None].double())[0].numpy()
    rng = np.random.default_rng(0)
    samples = mean.numpy() + (rng.standard_normal((200_000, 3)) * scales.numpy()) @ rot.T
    uv_s, _ = project_gl(samples, c2w.numpy().astype(float), K.numpy().astype(float))
    cov = np.cov(uv_s.T)
    a, b, c = proj.cov2d[0, 0].numpy()
    ewa = np.array([[a - LOWPASS_PX2, b], [b, c - LOWPASS_PX2]])
    # Sampling error of a covariance from 2e5 samples ~ sqrt(2/2e5) = 0.3%; linearisation is exact to ~1e-3.
    np.testing.assert_allclose(cov, ewa, rtol=0.02, atol=0.02 * np.abs(ewa).max())


# ---------------------------------------------------------------------------------------------
# Hard cases: finite values and gradients
# ---------------------------------------------------------------------------------------------
def _one_camera(width=32, height=32):
    return look_at_gl((0.0, 0.0, 1.0))[None], intrinsics(width, height, 1)


@pytest.mark.parametrize("scale", [1e-6, 1e3])
def test_extreme_scales(scale):
    gaussians, c2w, K = random_scene(20, 32, 32, seed=5)
    gaussians = (gaussians[0], torch.full_like(gaussians[1], scale), gaussians[2], torch.full((20,), 0.1), gaussians[4])
    image, alpha, grads = forward_backward(render, gaussians, c2w, K, 32, 32, torch.float32)
    assert_finite(image, alpha, *grads)
    ref_image, ref_alpha, _ = forward_backward(render_reference, gaussians, c2w, K, 32, 32, torch.float64)
    assert (alpha.double() - ref_alpha).abs().max() < 1e-4
    if scale > 1:  # each Gaussian covers every pixel almost uniformly: alpha = 1 - 0.9^20
        expected = 1 - 0.9**20
        assert ((alpha.double() - expected).abs() < 1e-3).all()


def test_zero_quaternion_is_identity():
    gaussians, c2w, K = random_scene(30, 32, 32, seed=6)
    zero = (gaussians[0], gaussians[1], torch.zeros(30, 4)) + gaussians[3:]
    identity = (gaussians[0], gaussians[1], torch.tensor([[1.0, 0, 0, 0]]).repeat(30, 1)) + gaussians[3:]
    image, alpha, grads = forward_backward(render, zero, c2w, K, 32, 32, torch.float32)
    assert_finite(image, alpha, *grads)
    assert (grads[2] == 0).all()  # the rotation is quadratic in q: flat at q = 0
    image_id, alpha_id = render(*identity, c2w, K, 32, 32)
    assert torch.allclose(image, image_id, atol=1e-6) and torch.allclose(alpha, alpha_id, atol=1e-6)
    _, _, ref_grads = forward_backward(render_reference, zero, c2w, K, 32, 32, torch.float64)
    assert_finite(*ref_grads)


def test_points_behind_or_on_the_camera_plane():
    c2w, K = _one_camera()
    # Camera at z = 1 looking down -z: depth = 1 - z. Behind (z = 2), on the plane (z = 1),
    # inside NEAR (z = 1 - NEAR/2), and one visible Gaussian at the origin.
    means = torch.tensor([[0.0, 0.0, 2.0], [0.01, 0.0, 1.0], [0.0, 0.01, 1.0 - NEAR / 2], [0.0, 0.0, 0.0]])
    gaussians = (means, torch.full((4, 3), 0.05), torch.randn(4, 4), torch.full((4,), 0.5), torch.ones(4))
    for fn, dtype in [(render, torch.float32), (render_reference, torch.float64)]:
        image, alpha, grads = forward_backward(fn, gaussians, c2w, K, 32, 32, dtype)
        assert_finite(image, alpha, *grads)
        for g in grads:
            assert (g[:3] == 0).all()  # culled: no gradient
        assert grads[0][3].abs().sum() > 0
        assert 0.4 < alpha.max().item() <= 0.5  # the visible one (its centre on a pixel corner)


def test_stacked_opaque_gaussians():
    """60 Gaussians of opacity 0.999 on top of each other: alpha clamps, T stops, no underflow."""
    c2w, K = _one_camera()
    n = 60
    means = torch.zeros(n, 3) + torch.linspace(0, 0.01, n)[:, None] * torch.tensor([0.0, 0.0, 1.0])
    gaussians = (means, torch.full((n, 3), 0.1), torch.randn(n, 4), torch.full((n,), 0.999), torch.rand(n))
    for fn, dtype in [(render, torch.float32), (render_reference, torch.float64)]:
        image, alpha, grads = forward_backward(fn, gaussians, c2w, K, 32, 32, dtype)
        assert_finite(image, alpha, *grads)
        centre = alpha[0, 16, 16].item()
        assert 0.99 <= centre <= 1.0 - TRANSMITTANCE_THRESHOLD * 0.5
        assert (alpha <= 1).all() and (alpha >= 0).all() and (image >= 0).all()


def test_empty_scene():
    c2w, K = _one_camera(24, 16)
    empty = (torch.zeros(0, 3), torch.zeros(0, 3), torch.zeros(0, 4), torch.zeros(0), torch.zeros(0))
    for fn, dtype in [(render, torch.float32), (render_reference, torch.float64)]:
        image, alpha, grads = forward_backward(fn, empty, c2w, K, 24, 16, dtype)
        assert image.shape == alpha.shape == (1, 16, 24)
        assert (image == 0).all() and (alpha == 0).all()
        assert [tuple(g.shape) for g in grads] == [(0, 3), (0, 3), (0, 4), (0,), (0,)]


def test_all_culled_scene():
    c2w, K = _one_camera()
    behind = (torch.tensor([[0.0, 0.0, 3.0]]), torch.full((1, 3), 0.1), torch.randn(1, 4), torch.ones(1) * 0.5, torch.ones(1))
    image, alpha, grads = forward_backward(render, behind, c2w, K, 32, 32, torch.float32)
    assert (image == 0).all() and (alpha == 0).all()
    assert all((g == 0).all() for g in grads)


# ---------------------------------------------------------------------------------------------
# Input checks
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("fn", [render, render_reference])
@pytest.mark.parametrize(
    "index, bad, name",
    [
        (0, torch.zeros(5, 2), "means"),
        (1, torch.zeros(5, 2), "scales"),
        (2, torch.zeros(5, 3), "quats"),
        (3, torch.zeros(4), "opacities"),
        (4, torch.zeros(5, 1), "colors"),
        (5, torch.zeros(2, 3, 4), "c2w"),
        (6, torch.zeros(1, 3, 3), "K"),
    ],
)
def test_bad_shapes_name_the_tensor(fn, index, bad, name):
    args = [
        torch.zeros(5, 3),
        torch.ones(5, 3),
        torch.zeros(5, 4),
        torch.ones(5),
        torch.ones(5),
        torch.eye(4).expand(2, 4, 4),
        intrinsics(8, 8, 2),
    ]
    args[index] = bad
    with pytest.raises(ValueError, match=rf"\b{name}\b.*{tuple(bad.shape)}".replace("(", r"\(").replace(")", r"\)")):
        fn(*args, 8, 8)


def test_bad_size():
    c2w, K = _one_camera()
    with pytest.raises(ValueError, match="width"):
        render(torch.zeros(1, 3), torch.ones(1, 3), torch.zeros(1, 4), torch.ones(1), torch.ones(1), c2w, K, 0, 8)
