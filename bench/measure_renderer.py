"""Measure the Gaussian splatting renderer (wildsmoke.render.splat): fast path against the dense reference.

    python bench/measure_renderer.py [--out bench/results] [--repeats 20] [--ref-repeats 3]

Scenes (smoke-like, in the world unit of wildsmoke.cameras): N grey Gaussians in a ball of
radius 0.3 about the origin, std-devs 0.01-0.04 (log-uniform; 1.4-5.6 px), opacities 0.02-0.62,
radiance 0-1, seen from one world unit by 128x128 cameras (focal 1.1 x 128 px, ~50 deg field).

- N = 1,000 and 5,000, one camera: median wall ms of forward + backward (the loss is a fixed
  random linear function of image and alpha), fast (after warm-up) and reference, and the
  agreement of the two: max |image - ref|, max |alpha - ref|, and ||g - g_ref|| / ||g_ref|| for
  each of means, scales, quats, opacities, colors.
- A training-like batch, fast only: 2,000 Gaussians, 6 cameras, 128x128.

torch and taichi run on 2 threads. OMP_WAIT_POLICY defaults to PASSIVE here (see
../shared/DESIGN.md: spinning OpenMP threads slow torch ~30x when another process is busy);
the machine's load average is recorded. Writes renderer.json and renderer.md.
"""

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from wildsmoke.core.taichi_runtime import init as taichi_init  # noqa: E402
from wildsmoke.render.splat.projection import project  # noqa: E402
from wildsmoke.render.splat.reference import render_reference  # noqa: E402
from wildsmoke.render.splat.tiles import _bin, render  # noqa: E402

THREADS = 2
SIZE = 128
INPUTS = ("means", "scales", "quats", "opacities", "colors")


def look_at_gl(eye, target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0)) -> np.ndarray:
    eye, target, up = (np.asarray(v, float) for v in (eye, target, up))
    back = (eye - target) / np.linalg.norm(eye - target)
    right = np.cross(up, back)
    right /= np.linalg.norm(right)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = right, np.cross(back, right), back, eye
    return m


def scene(n: int, cams: int, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    direction = torch.randn(n, 3, generator=g)
    radius = 0.3 * torch.rand(n, 1, generator=g) ** (1 / 3)
    means = direction / direction.norm(dim=1, keepdim=True).clamp_min(1e-12) * radius
    scales = 0.01 * torch.exp(torch.rand(n, 3, generator=g) * math.log(4.0))
    quats = torch.randn(n, 4, generator=g)
    opacities = 0.02 + 0.6 * torch.rand(n, generator=g)
    colors = torch.rand(n, generator=g)
    azimuths = np.radians(np.linspace(-30.0, 30.0, cams)) if cams > 1 else np.zeros(1)
    eyes = [(math.sin(a), 0.15, math.cos(a)) for a in azimuths]
    c2w = torch.tensor(np.stack([look_at_gl(e) for e in eyes]), dtype=torch.float32)
    f = 1.1 * SIZE
    K = torch.tensor([[f, 0.0, SIZE / 2], [0.0, f, SIZE / 2], [0.0, 0.0, 1.0]]).expand(cams, 3, 3).clone()
    return (means, scales, quats, opacities, colors), c2w, K


def make_step(fn, gaussians, c2w, K, dtype):
    leaves = [x.detach().to(dtype).requires_grad_(True) for x in gaussians]
    c2w, K = c2w.to(dtype), K.to(dtype)
    g = torch.Generator().manual_seed(1)
    shape = (c2w.shape[0], SIZE, SIZE)
    w_image, w_alpha = torch.randn(shape, generator=g).to(dtype), torch.randn(shape, generator=g).to(dtype)

    def forward():
        return fn(*leaves, c2w, K, SIZE, SIZE)

    def step():
        for x in leaves:
            x.grad = None
        image, alpha = forward()
        ((image * w_image).sum() + (alpha * w_alpha).sum()).backward()
        return image.detach(), alpha.detach(), [x.grad.detach().clone() for x in leaves]

    return forward, step


def timed(fn, repeats: int, warmup: int) -> dict:
    for _ in range(warmup):
        fn()
    times, cpu = [], time.process_time()
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(1e3 * (time.perf_counter() - start))
    cpu = 1e3 * (time.process_time() - cpu)  # all threads of this process
    q = np.percentile(times, [10, 90]) if len(times) > 1 else [times[0], times[0]]
    return {
        "median": statistics.median(times),
        "p10": float(q[0]),
        "p90": float(q[1]),
        "repeats": repeats,
        "threads_busy": cpu / max(sum(times), 1e-9),
    }  # CPU time / wall time: ~2 when both threads ran


def agreement(fast, ref) -> dict:
    image, alpha, grads = fast
    ref_image, ref_alpha, ref_grads = ref
    return {
        "image_max_abs": float((image.double() - ref_image).abs().max()),
        "alpha_max_abs": float((alpha.double() - ref_alpha).abs().max()),
        "grad_rel": {
            name: float((g.double() - r).norm() / r.norm().clamp_min(1e-300)) for name, g, r in zip(INPUTS, grads, ref_grads)
        },
    }


def case(n: int, cams: int, repeats: int, ref_repeats: int, with_reference: bool) -> dict:
    gaussians, c2w, K = scene(n, cams)
    forward, step = make_step(render, gaussians, c2w, K, torch.float32)
    fast_out = step()  # compiles the kernels (or loads them from taichi's offline cache)
    with torch.no_grad():
        proj = project(gaussians[0], gaussians[1], gaussians[2], c2w, K, SIZE, SIZE)
        pairs = _bin(proj, gaussians[3], SIZE, SIZE).n_pairs
    result = {
        "gaussians": n,
        "cameras": cams,
        "width": SIZE,
        "height": SIZE,
        "tile_pairs": pairs,
        "mean_alpha": float(fast_out[1].mean()),
        "fast_ms": {"forward_backward": timed(step, repeats, warmup=5), "forward": timed(forward, repeats, warmup=2)},
    }
    if with_reference:
        _, ref_step = make_step(render_reference, gaussians, c2w, K, torch.float64)
        times = []
        for _ in range(max(1, ref_repeats)):
            start = time.perf_counter()
            ref_out = ref_step()
            times.append(1e3 * (time.perf_counter() - start))
        result["reference_ms"] = {"forward_backward": {"median": statistics.median(times), "runs": times}}
        result["speedup"] = result["reference_ms"]["forward_backward"]["median"] / result["fast_ms"]["forward_backward"]["median"]
        result["agreement"] = agreement(fast_out, ref_out)
    return result


def markdown(report: dict) -> str:
    lines = [
        "| Gaussians | cameras | tile pairs | fast fwd+bwd ms (p10-p90) | threads busy | fast fwd ms "
        "| reference fwd+bwd ms | speedup | max abs image / alpha "
        "| grad rel. error (means, scales, quats, opacities, colors) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in report["cases"]:
        fb, fw = c["fast_ms"]["forward_backward"], c["fast_ms"]["forward"]
        row = [
            str(c["gaussians"]),
            str(c["cameras"]),
            str(c["tile_pairs"]),
            f"{fb['median']:.1f} ({fb['p10']:.1f}-{fb['p90']:.1f})",
            f"{fb['threads_busy']:.1f}",
            f"{fw['median']:.1f}",
        ]
        if "reference_ms" in c:
            a = c["agreement"]
            row += [
                f"{c['reference_ms']['forward_backward']['median']:.0f}",
                f"{c['speedup']:.0f}x",
                f"{a['image_max_abs']:.1e} / {a['alpha_max_abs']:.1e}",
                ", ".join(f"{a['grad_rel'][k]:.1e}" for k in INPUTS),
            ]
        else:
            row += ["-", "-", "-", "-"]
        lines.append("| " + " | ".join(row) + " |")
    env = report["environment"]
    lines += [
        "",
        "threads busy: CPU time / wall time of the timed fast runs (2.0 when both threads worked "
        "throughout; less when another process held a core).",
        "",
        f"{SIZE}x{SIZE} px; torch {env['torch']}, taichi {env['taichi']}, {env['threads']} threads "
        f"(OMP_WAIT_POLICY={env['omp_wait_policy']}); load average before/after "
        f"{env['load_before']:.2f}/{env['load_after']:.2f} on {env['cpus']} CPUs; "
        f"{env['wall_s']:.0f} s in all.",
    ]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=REPO / "bench" / "results")
    parser.add_argument("--repeats", type=int, default=20, help="timed fast runs per case")
    parser.add_argument("--ref-repeats", type=int, default=3, help="timed reference runs per case")
    args = parser.parse_args(argv)
    torch.set_num_threads(THREADS)
    taichi_init(THREADS)
    import taichi

    start, load_before = time.perf_counter(), os.getloadavg()[0]
    cases = [
        case(1000, 1, args.repeats, args.ref_repeats, True),
        case(5000, 1, args.repeats, args.ref_repeats, True),
        case(2000, 6, args.repeats, args.ref_repeats, False),
    ]
    report = {
        "environment": {
            "torch": torch.__version__,
            "taichi": ".".join(map(str, taichi.__version__)),
            "threads": THREADS,
            "omp_wait_policy": os.environ.get("OMP_WAIT_POLICY"),
            "cpus": os.cpu_count(),
            "machine": platform.processor() or platform.machine(),
            "load_before": load_before,
            "load_after": os.getloadavg()[0],
            "wall_s": time.perf_counter() - start,
        },
        "cases": cases,
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "renderer.json").write_text(json.dumps(report, indent=2) + "\n")
    (args.out / "renderer.md").write_text(markdown(report))
    print(markdown(report))
    return 0


if __name__ == "__main__":
    sys.exit(main())
