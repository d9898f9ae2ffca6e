"""Training pairs for a learned view prior: plumes simulated and rendered by the project itself (issue: a view
prior of our own). Pure numerics, seeded.

Each plume is a :class:`~wildsmoke.suite.synthetic.SceneSpec` drawn at random (sources, buoyancy,
wind and its turn, turbulence through the solver's seeded field, how long the source has run,
density scale, light or dense) and simulated by :func:`~wildsmoke.suite.synthetic.simulate_density`.
Each sample picks a frame and a camera at random (azimuth, pitch and radius about the smoke's
centroid, focal, the smoke's place in the frame) and a shading (ambient, top light and its self-shadowing, extinction), and
renders with :func:`~wildsmoke.render.volume.render_density`: the frame and its two neighbours at
that camera (the input, and what temporal consistency is measured on), and the frame at that
camera turned by each azimuth offset (the views to predict) about the smoke's centroid at a frame
from 0 to t, as :func:`~wildsmoke.views.schedule.orbit_pose` turns the views stage's cameras about
the centre of the initial points (of the clip's first frame) while the plume rises away from it;
SMOKE_POINTS such points of that frame, drawn by density, and as many of frame t come with each sample.
No scored scene (toy, the development scenes, real footage) or its ground truth is used.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from wildsmoke.render.volume import render_density
from wildsmoke.settings import check_settings, setting
from wildsmoke.suite.synthetic import GRID_LO, VOXEL, SceneSpec, look_at, simulate_density
from wildsmoke.views.schedule import orbit_pose

# Ranges the plumes, cameras and shading are drawn from (uniform unless said): wide around the suite's
# and the views stage's own, so that a clip's smoke and camera fall inside them.
SOURCE_RADIUS = (2.0, 4.5)  # cells
SOURCE_RUN = (0, 12)  # frames the source has run before the first: with 32 frames the plume (about a cell a frame)
#                       stays below the grid's lid (50 cells)
DENSITY_SCALE = (0.5, 2.0)
BUOYANCY = (0.05, 0.16)  # cells / frame^2 per unit density
WIND = (0.0, 0.012)  # cells / frame^2
WIND_TURN_DEG = (-120.0, 120.0)
PITCH_DEG = (-10.0, 35.0)
RADIUS = (1.6, 2.8)  # world units from the smoke's centroid
FOCAL_FACTOR = (0.9, 1.8)  # focal length / image width, at most radius / MIN_FIELD_WIDTH
MIN_FIELD_WIDTH = 1.2  # world units the image spans at the centroid: the plume (about 1 wide) stays in frame
LOOK_JITTER = 0.08  # world units, each axis: the look-at point about the smoke's centroid (its place in the frame)
SMOKE_POINTS = 200  # smoke points a sample carries (the cameras stage gives 100-300): cells drawn by density
DENSITY_FLOOR = 1e-12  # a frame whose density sums below this has no centroid: the grid's centre stands in
SIGMA_SCALE = (6.0, 80.0)  # extinction per unit density, log-uniform: the suite's light (9) to dense (80)
AMBIENT = (0.35, 0.75)
LIGHT = (0.15, 0.6)
IMAGE_DTYPE = np.float16  # renders stored at 11 bits of mantissa, finer than the 8-bit video they stand for: half the bytes


@dataclass(frozen=True)
class PriorDataConfig:
    """How much training data for the view prior, and at what size."""

    plumes: int = setting(160, "plumes simulated, each drawn at random", minimum=1)
    frames: int = setting(32, "frames simulated a plume", minimum=3)
    samples_per_plume: int = setting(4, "frames rendered a plume, each at its own random camera and shading", minimum=1)
    size: int = setting(128, "side of the square renders", unit="px", minimum=16, maximum=512)
    offsets: tuple[float, ...] = setting(
        (-30.0, -20.0, -10.0, 10.0, 20.0, 30.0),
        "azimuth offsets of the views to predict (the views stage's), each in [-180, 180]",
        unit="deg",
        minimum=-180,
        maximum=180,
        min_items=1,
    )
    seed: int = setting(0, "seed of every draw", minimum=0)

    def __post_init__(self):
        check_settings(self)


@dataclass(frozen=True)
class PriorSamples:
    """Rendered training pairs, N = plumes x samples_per_plume, V offsets, S px.

    ``input_smoke``, ``input_alpha`` (N,3,S,S) IMAGE_DTYPE: frames t-1, t, t+1 at the input camera;
    ``view_smoke``, ``view_alpha`` (N,V,S,S): frame t at the camera turned about ``pivot`` (N,3) (the
    smoke's centroid at a frame from 0 to t, world units) by each of ``offsets`` (V,) deg; ``points`` (N,P,3)
    smoke points of that frame (the pipeline's initial points), ``frame_points`` (N,P,3) those of frame t
    (each frame's own, as DUSt3R measures them); ``c2w`` (N,4,4) OpenGL, ``k`` (N,3,3) px, ``pitch_deg`` (N,),
    ``focal_factor`` (N,) (focal / S), ``sigma_scale`` (N,), ``plume`` (N,) the plume index, ``frame`` (N,) t.
    """

    input_smoke: np.ndarray
    input_alpha: np.ndarray
    view_smoke: np.ndarray
    view_alpha: np.ndarray
    offsets: np.ndarray
    pivot: np.ndarray
    points: np.ndarray
    frame_points: np.ndarray
    c2w: np.ndarray
    k: np.ndarray
    pitch_deg: np.ndarray
    focal_factor: np.ndarray
    sigma_scale: np.ndarray
    plume: np.ndarray
    frame: np.ndarray


def random_plume(rng: np.random.Generator, frames: int, size: int) -> SceneSpec:
    """A plume drawn from the ranges above (one or two sources, light or dense)."""
    return SceneSpec(
        frames=frames,
        size=size,
        seed=int(rng.integers(2**31)),
        smoke=str(rng.choice(["light", "dense"])),
        density_scale=float(rng.uniform(*DENSITY_SCALE)),
        plumes=int(rng.integers(1, 3)),
        source_radius=float(rng.uniform(*SOURCE_RADIUS)),
        source_start=-int(rng.integers(*SOURCE_RUN)),
        buoyancy=float(rng.uniform(*BUOYANCY)),
        wind=float(rng.uniform(*WIND)),
        wind_angle_deg=float(rng.uniform(0.0, 360.0)),
        wind_turn_deg=float(rng.uniform(*WIND_TURN_DEG)),
    )


def random_camera(rng: np.random.Generator, size: int, pivot: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float]:
    """(c2w (4,4) OpenGL, K (3,3) px, pitch deg, focal factor) of a camera on a sphere about ``pivot`` (3,), looking at
    a point near it."""
    azimuth, pitch = math.radians(rng.uniform(0.0, 360.0)), rng.uniform(*PITCH_DEG)
    radius = rng.uniform(*RADIUS)
    focal = rng.uniform(FOCAL_FACTOR[0], max(FOCAL_FACTOR[0], min(FOCAL_FACTOR[1], radius / MIN_FIELD_WIDTH)))
    p = math.radians(pitch)
    position = pivot + radius * np.array([math.cos(p) * math.sin(azimuth), math.sin(p), math.cos(p) * math.cos(azimuth)])
    k = np.array([[focal * size, 0.0, size / 2.0], [0.0, focal * size, size / 2.0], [0.0, 0.0, 1.0]])
    return look_at(position, pivot + rng.uniform(-LOOK_JITTER, LOOK_JITTER, 3)), k, float(pitch), float(focal)


def smoke_points(density: np.ndarray, rng: np.random.Generator, count: int) -> tuple[np.ndarray, np.ndarray]:
    """(centroid (3,), ``count`` points (count,3)) of one frame's density (X,Y,Z), world units: cell centres drawn
    with probability by density (the grid's centre and its cells uniformly for an empty frame)."""
    weights = np.asarray(density, np.float64).ravel()
    total = weights.sum()
    if total < DENSITY_FLOOR:
        weights, total = np.ones_like(weights), float(weights.size)
    cells = np.stack(np.unravel_index(np.arange(weights.size), density.shape), axis=1)
    centres = GRID_LO + (cells + 0.5) * VOXEL
    centroid = (centres * weights[:, None]).sum(0) / total
    drawn = rng.choice(weights.size, size=count, p=weights / total)
    return centroid, centres[drawn] + rng.uniform(-0.5, 0.5, (count, 3)) * VOXEL


def make_samples(config: PriorDataConfig, progress: Callable[[int], object] | None = None) -> PriorSamples:
    """Simulate ``config.plumes`` plumes and render ``samples_per_plume`` samples of each; ``progress(1)`` per plume."""
    rng = np.random.default_rng(config.seed)
    size, offsets = config.size, np.asarray(config.offsets, np.float64)
    out = {name: [] for name in PriorSamples.__dataclass_fields__ if name != "offsets"}
    for plume in range(config.plumes):
        spec = random_plume(rng, config.frames, size)
        density = simulate_density(spec, np.random.default_rng(spec.seed))
        for _ in range(config.samples_per_plume):
            t = int(rng.integers(1, config.frames - 1))
            pivot_frame = int(rng.integers(0, t + 1))  # the pipeline's orbit centre: its initial points' frame, earlier
            pivot, points = smoke_points(density[pivot_frame], rng, SMOKE_POINTS)
            _, frame_points = smoke_points(density[t], rng, SMOKE_POINTS)
            c2w, k, pitch, focal = random_camera(rng, size, pivot)
            sigma = float(math.exp(rng.uniform(*np.log(SIGMA_SCALE))))
            shading = {"ambient": float(rng.uniform(*AMBIENT)), "light": float(rng.uniform(*LIGHT))}
            inputs = [render_density(density[s], GRID_LO, VOXEL, sigma, c2w, k, size, size, **shading) for s in (t - 1, t, t + 1)]
            views = [
                render_density(density[t], GRID_LO, VOXEL, sigma, orbit_pose(c2w, pivot, float(a)), k, size, size, **shading)
                for a in offsets
            ]
            sample = {
                "input_smoke": np.stack([s for s, _ in inputs]),
                "input_alpha": np.stack([a for _, a in inputs]),
                "view_smoke": np.stack([s for s, _ in views]),
                "view_alpha": np.stack([a for _, a in views]),
                "pivot": pivot,
                "points": points,
                "frame_points": frame_points,
                "c2w": c2w,
                "k": k,
                "pitch_deg": pitch,
                "focal_factor": focal,
                "sigma_scale": sigma,
                "plume": plume,
                "frame": t,
            }
            for name, value in sample.items():
                out[name].append(value)
        if progress is not None:
            progress(1)
    arrays = {name: np.asarray(values) for name, values in out.items()}
    for name in ("input_smoke", "input_alpha", "view_smoke", "view_alpha"):
        arrays[name] = arrays[name].astype(IMAGE_DTYPE)
    return PriorSamples(offsets=offsets, **arrays)


def builtin_views(samples: PriorSamples) -> tuple[np.ndarray, np.ndarray]:
    """The built-in generator's views of each sample's frame t at ``samples.offsets`` about the centre of its initial
    points, its depth from frame t's own (as the views stage runs it on a DUSt3R scene) -> (smoke, alpha)
    (N,V,S,S) float32: the baseline a learned prior must beat."""
    from wildsmoke.views.lift import builtin
    from wildsmoke.views.schedule import ViewsConfig

    config = ViewsConfig(offsets=tuple(float(a) for a in samples.offsets))
    smoke, alpha = [], []
    for i in range(len(samples.plume)):
        views = builtin(
            samples.input_smoke[i, 1:2],
            samples.input_alpha[i, 1:2],
            samples.c2w[i : i + 1],
            samples.k[i],
            samples.points[i],
            config,
            [samples.frame_points[i]],
        )
        smoke.append(views.images[0])
        alpha.append(views.alpha[0])
    return np.asarray(smoke, np.float32), np.asarray(alpha, np.float32)
