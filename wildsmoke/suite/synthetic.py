"""Synthetic smoke clips with full ground truth, from the project's own solver and renderer. Pure numerics.

:func:`synthesize` turns a :class:`SceneSpec` into everything a provided scene of
``../shared/data`` holds (``data/README.md`` there, DESIGN.md "Formats"): the arrays of ``gt.npz``
and ``dust3r.npz``, the uint8 frames of the video and the reference mask. It is seeded: one
spec gives the same arrays every time.

- Smoke: :mod:`wildsmoke.eulerian` on 30x50x30 cells (``voxel`` 1/30 world units, the grid's
  corner at ``GRID_LO``), one step per video frame: a density source near the floor of the grid
  (one or two plumes, jittered by the seed), buoyancy, and a horizontal side force that turns
  slowly over the clip. The source may start after the clip does (smoke absent at first) or
  stop before its end.
- Rendering: :func:`wildsmoke.render.volume.render_density` (emission-absorption, top-light
  self-shadowing) along the input path and from the fixed camera of frame 0.
- Background: a 3D set, so that a moving camera sees parallax: the ground plane y = 0 and a
  cylinder of radius ``CYLINDER_RADIUS`` about the y axis, textured procedurally (no
  photographs: seeded multi-scale noise, stripes, blobs, text-like patches; or bright and
  white regions, a sky gradient, a uniform pale wall, greys near the smoke's); ``moving`` adds a
  textured disc that crosses behind the smoke. Colours are supersampled
  ``BACKGROUND_SUPERSAMPLE`` times per axis; depths are exact at pixel centres.
- Cameras (OpenGL camera-to-world, y up, looking at ``(0, target_height, 0)``): ``orbit``
  (azimuth from start to end), ``rising`` (a crane: pitch from start to end), ``handheld`` (the
  start pose with seeded smooth shake), ``static``, ``dolly`` (radius from start to end). A zoom
  (focal change) cannot be written: gt.npz has one ``K`` (3, 3), which scripts/evaluate_views.py
  applies to every frame, so the dolly-in stands for it.
- Composite: ``frame = smoke + (1 - alpha) * background`` (premultiplied grey smoke).
- dust3r.npz: what DUSt3R's alignment would give, exactly: OpenCV camera-to-world
  ``inv(C0 F) (C_t F)`` (F = diag(1,-1,-1,1)) with translations times ``DUST3R_SCALE``; points
  in that frame and scale; a pixel whose opacity exceeds ``SURFACE_ALPHA`` shows the smoke's
  surface (the depth where its accumulated opacity reaches half its total), others the background.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from wildsmoke.core.geometry import F_FLIP, camera_rays_gl, pixel_centres
from wildsmoke.render.volume import ray_box, render_density, sample_volume
from wildsmoke.simulate.eulerian import solver as eulerian_solver
from wildsmoke.simulate.eulerian.solver import initial_state, make_setup
from wildsmoke.simulate.eulerian.state import Effects, SolverConfig

SMOKE_KINDS = ("light", "dense")
BACKGROUNDS = ("photo", "bright", "sky", "wall", "grey", "moving")
CAMERAS = ("orbit", "rising", "handheld", "static", "dolly")

# The grid of the provided scenes (data/README.md): 30x50x30 cells, 1/30 world units each, its
# floor at y = 0, centred on the y axis.
GRID_SHAPE = (30, 50, 30)
VOXEL = 1.0 / 30.0
GRID_LO = np.array([-0.5, 0.0, -0.5])
# Extinction per unit density and world unit: the provided scenes' (light: 9, dense: 80).
SIGMA_SCALE = {"light": 9.0, "dense": 80.0}
FOCAL_FACTOR = 1.25  # default focal length in px = 1.25 x width (data/README.md)
REFERENCE_ALPHA = 0.03  # the reference mask: opacity of the reference frame above this (data/README.md)

# Smoke source, in cells: its centre's height above the grid floor, the z offset of each of two
# plumes from the grid's centre (across the default azimuths' view, which looks along about +x,
# so that the two stand side by side), and the jitter of the source centre per frame (the seed's
# turbulence: the solver itself has no noise).
SOURCE_HEIGHT = 4.0
TWO_PLUME_OFFSET = 7.5
SOURCE_JITTER = 0.6
# Density added per frame at the source's centre (Gaussian profile), times density_scale;
# with the default buoyancy it gives a peak density near 1.3, like the provided scenes.
SOURCE_RATE = 0.15
SOURCE_FLICKER = 0.3  # relative seeded variation of the source's rate, frame to frame
SOURCE_SPEED = 1.0  # cells / frame: the upward speed the source's air is given (an inflow, no bulb at the floor)
# Seeded turbulence, cells / frame added each frame to the horizontal velocity: a random field
# of TURBULENCE_CELLS coarse cells per axis, upsampled (the solver itself has no noise).
TURBULENCE = 0.05
TURBULENCE_CELLS = (4, 6, 4)
# Upward acceleration in cells / frame^2 at unit density: the plume climbs the 50 cells in about
# 40 frames (1.7 s at 24 fps), as in the provided scenes.
BUOYANCY = 0.1
# Semi-Lagrangian and MacCormack (with its revert limiter) are stable at any CFL number; the
# solver's default of 1 only splits steps into substeps, which cost time here and change little.
MAX_CFL = 2.5

# Background set (world units): the cylinder's radius (the provided scenes'), the height range
# its texture spans, the ground texture's half-size, texture sizes (px).
CYLINDER_RADIUS = 6.0
CYLINDER_Y = (-0.5, 4.5)
GROUND_HALF = 6.0
CYLINDER_TEXTURE = (768, 3072)
PALETTE_SATURATION = 0.5  # random palette colours pulled halfway to their grey: photographs are rarely garish
GROUND_TEXTURE = (1024, 1024)
BACKGROUND_SUPERSAMPLE = 2
# The moving object: a disc of this radius, this far behind the look-at point from camera 0,
# crossing this many world units left to right over the clip.
DISC_RADIUS = 0.45
DISC_DISTANCE = 2.6
DISC_TRAVEL = 2.4
DISC_TEXTURE = (256, 256)
SMOKE_GREY = 0.72  # about the grey of render_density's smoke (ambient 0.6 + light 0.35 x shadow)

# dust3r.npz: DUSt3R's scale relative to ours, the opacity above which a pixel shows the smoke's
# surface, and confidences (DUSt3R's are >= 1): background, the smoke's surface (plus
# DUST3R_SMOKE_CONF_GAIN x opacity), and pixels of faint smoke (ambiguous depth).
DUST3R_SCALE = 0.7
SURFACE_ALPHA = 0.3
DUST3R_BACKGROUND_CONF = 6.0
DUST3R_SMOKE_CONF = 1.5
DUST3R_SMOKE_CONF_GAIN = 2.0
DUST3R_FAINT_CONF = 1.2

# Guards.
DIRECTION_FLOOR = 1e-9  # ray direction components below this are treated as parallel
NORM_FLOOR = 1e-12  # vectors are normalised by at least this length
ALPHA_FLOOR = 1e-6  # pixels with less opacity have no smoke surface
FAR_DEPTH = 1e3  # world units: "no hit" for the ray intersections


@dataclass(frozen=True)
class SceneSpec:
    """One synthetic clip.

    frames, size (px, square), seed, fps. smoke: light | dense (sets sigma_scale);
    density_scale: times the source's rate; plumes: 1 or 2; source_radius (cells);
    source_start, source_stop: frames at which the source starts and stops (negative start: it
    ran that long before the clip; stop None: never). buoyancy: cells / frame^2 per unit density.
    wind: the side force, cells / frame^2,
    turning by wind_turn_deg over the clip from wind_angle_deg (about y, 0 = +x).
    background: one of BACKGROUNDS. camera: one of CAMERAS; azimuth_deg, pitch_deg, radius
    (world units): (start, end) of the path (which ones move depends on ``camera``);
    target_height: the look-at point's y; shake_deg, shake_units: handheld shake amplitudes.
    focal: focal length / width (a wide lens below FOCAL_FACTOR, a long one above).
    reference_frame: the frame whose opacity gives the reference mask (a later one when the
    smoke is absent at first).
    """

    frames: int = 64
    size: int = 128
    seed: int = 0
    fps: float = 24.0
    smoke: str = "light"
    density_scale: float = 1.0
    plumes: int = 1
    source_radius: float = 3.0
    source_start: int = -30
    source_stop: int | None = None
    buoyancy: float = BUOYANCY
    wind: float = 0.004
    wind_angle_deg: float = 0.0
    wind_turn_deg: float = 90.0
    background: str = "photo"
    camera: str = "orbit"
    azimuth_deg: tuple[float, float] = (-105.0, -45.0)
    pitch_deg: tuple[float, float] = (10.0, 10.0)
    radius: tuple[float, float] = (2.1, 2.1)
    target_height: float = 0.8
    shake_deg: float = 0.6
    shake_units: float = 0.015
    focal: float = FOCAL_FACTOR
    reference_frame: int = 0

    def __post_init__(self):
        for name, value, allowed in (
            ("smoke", self.smoke, SMOKE_KINDS),
            ("background", self.background, BACKGROUNDS),
            ("camera", self.camera, CAMERAS),
        ):
            if value not in allowed:
                raise ValueError(f"SceneSpec.{name} = {value!r}; expected one of {list(allowed)}")
        checks = {
            "frames": self.frames >= 2,
            "reference_frame": 0 <= self.reference_frame < self.frames,
            "size": self.size >= 16,
            "fps": self.fps > 0,
            "density_scale": self.density_scale > 0,
            "plumes": self.plumes in (1, 2),
            "source_radius": self.source_radius > 0,
            "focal": self.focal > 0,
            "buoyancy": self.buoyancy >= 0,
            "radius": min(self.radius) > 0 and max(self.radius) < CYLINDER_RADIUS,
        }
        for name, ok in checks.items():
            if not ok:
                expected = f"; expected 0..{self.frames - 1} (frames = {self.frames})" if name == "reference_frame" else ""
                raise ValueError(f"SceneSpec.{name} = {getattr(self, name)!r} is out of range{expected}")

    @staticmethod
    def from_settings(settings: dict) -> "SceneSpec":
        """From a validated config entry (lists become tuples)."""
        return SceneSpec(**{k: tuple(v) if isinstance(v, list) else v for k, v in settings.items()})


@dataclass(frozen=True)
class Scene:
    """A synthesized clip: ``gt`` and ``dust3r`` (the npz arrays, DESIGN.md), ``video (T,H,W,3)`` uint8
    (the lossless frames; gt["video"] is the same array), ``reference_mask (H,W)`` bool."""

    gt: dict
    dust3r: dict
    video: np.ndarray
    reference_mask: np.ndarray


# ---------------------------------------------------------------------------------------------
# Smoke
# ---------------------------------------------------------------------------------------------
def _source_centres(spec: SceneSpec) -> list[np.ndarray]:
    x, _, z = (0.5 * n for n in GRID_SHAPE)
    offsets = [0.0] if spec.plumes == 1 else [-TWO_PLUME_OFFSET, TWO_PLUME_OFFSET]
    return [np.array([x, SOURCE_HEIGHT, z + dz]) for dz in offsets]


def _blob(centre: np.ndarray, radius: float) -> np.ndarray:
    """(X,Y,Z) Gaussian of ``radius`` cells (its sigma) about ``centre`` (cells), peak 1."""
    axes = [np.arange(n) + 0.5 - c for n, c in zip(GRID_SHAPE, centre)]
    d2 = axes[0][:, None, None] ** 2 + axes[1][None, :, None] ** 2 + axes[2][None, None, :] ** 2
    return np.exp(-0.5 * d2 / radius**2).astype(np.float32)


def _turbulence(rng: np.random.Generator, shape: tuple, device) -> torch.Tensor:
    """A smooth random field of ``shape`` (a face array), amplitude about TURBULENCE cells / frame."""
    coarse = torch.as_tensor(rng.normal(0.0, TURBULENCE, TURBULENCE_CELLS).astype(np.float32))[None, None]
    return F.interpolate(coarse, size=tuple(shape), mode="trilinear", align_corners=True)[0, 0].to(device)


def simulate_density(spec: SceneSpec, rng: np.random.Generator) -> np.ndarray:
    """Density (T, 30, 50, 30) >= 0, one frame per solver step (dt = 1 frame), float32."""
    centres = _source_centres(spec)
    effects = Effects(buoyancy=spec.buoyancy, reference_density=1.0)
    setup = make_setup(GRID_SHAPE, effects, SolverConfig(max_cfl=MAX_CFL))
    zero = np.zeros(GRID_SHAPE, np.float32)
    state = initial_state(zero, np.zeros(GRID_SHAPE + (3,), np.float32), setup)
    first = min(spec.source_start, 0)
    out = np.zeros((spec.frames,) + GRID_SHAPE, np.float32)
    for t in range(first, spec.frames):
        emitting = t >= spec.source_start and (spec.source_stop is None or t < spec.source_stop)
        if emitting:
            rate = SOURCE_RATE * spec.density_scale * (1.0 + SOURCE_FLICKER * rng.uniform(-1.0, 1.0))
            add = sum(_blob(c + rng.normal(0.0, SOURCE_JITTER, 3) * (1, 0, 1), spec.source_radius) for c in centres)
            device = state.density.device
            inflow = torch.as_tensor(SOURCE_SPEED * np.minimum(add, 1.0), device=device)
            v = state.v.clone()
            v[:, :-1] = torch.maximum(v[:, :-1], inflow)
            state = replace(state, density=state.density + torch.as_tensor(rate * add, device=device), v=v)
        state = replace(
            state,
            u=state.u + _turbulence(rng, state.u.shape, state.u.device),
            w=state.w + _turbulence(rng, state.w.shape, state.w.device),
        )
        angle = math.radians(spec.wind_angle_deg + spec.wind_turn_deg * max(t, 0) / max(spec.frames - 1, 1))
        wind = (spec.wind * math.cos(angle), 0.0, spec.wind * math.sin(angle))
        setup = replace(setup, effects=replace(effects, wind=wind if spec.wind else None))
        if t >= 0:
            out[t] = state.density.cpu().numpy()
        state = eulerian_solver.step(state, 1.0, setup)
    return np.maximum(out, 0.0)


# ---------------------------------------------------------------------------------------------
# Cameras
# ---------------------------------------------------------------------------------------------
def look_at(position: np.ndarray, target: np.ndarray) -> np.ndarray:
    """OpenGL camera-to-world 4x4 at ``position`` looking at ``target`` (world y up)."""
    forward = target - position
    forward = forward / max(np.linalg.norm(forward), NORM_FLOOR)
    right = np.cross(forward, [0.0, 1.0, 0.0])
    right = right / max(np.linalg.norm(right), NORM_FLOOR)
    up = np.cross(right, forward)
    c2w = np.eye(4)
    c2w[:3, 0], c2w[:3, 1], c2w[:3, 2], c2w[:3, 3] = right, up, -forward, position
    return c2w


def _rotation(axis_angle: np.ndarray) -> np.ndarray:
    return cv2.Rodrigues(np.asarray(axis_angle, np.float64).reshape(3, 1))[0]


def _smooth_noise(rng: np.random.Generator, frames: int, fps: float, dims: int) -> np.ndarray:
    """(frames, dims) seeded hand-held wobble in about [-1, 1]: three sinusoids of 0.3-2 Hz per
    dimension plus a little frame-to-frame jitter."""
    t = np.arange(frames)[:, None] / fps
    out = np.zeros((frames, dims))
    for _ in range(3):
        freq = rng.uniform(0.3, 2.0, dims)
        out += np.sin(2 * np.pi * freq * t + rng.uniform(0, 2 * np.pi, dims)) / 3.0
    return out + 0.1 * rng.normal(size=(frames, dims))


def camera_path(spec: SceneSpec, rng: np.random.Generator) -> np.ndarray:
    """OpenGL camera-to-world (T,4,4) of ``spec.camera`` (see the module's docstring)."""
    s = np.linspace(0.0, 1.0, spec.frames)
    moving = {"orbit": "azimuth", "rising": "pitch", "dolly": "radius"}.get(spec.camera)

    def path(name, ends):
        return ends[0] + (ends[1] - ends[0]) * s if moving == name else np.full(spec.frames, float(ends[0]))

    azimuth = np.radians(path("azimuth", spec.azimuth_deg))
    pitch = np.radians(path("pitch", spec.pitch_deg))
    radius = path("radius", spec.radius)
    target = np.array([0.0, spec.target_height, 0.0])
    position = target + radius[:, None] * np.stack(
        [np.cos(pitch) * np.sin(azimuth), np.sin(pitch), np.cos(pitch) * np.cos(azimuth)], axis=1
    )
    c2w = np.stack([look_at(p, target) for p in position])
    if spec.camera == "handheld":
        rotation = np.radians(spec.shake_deg) * _smooth_noise(rng, spec.frames, spec.fps, 3)
        shift = spec.shake_units * _smooth_noise(rng, spec.frames, spec.fps, 3)
        for t in range(spec.frames):
            local = np.eye(4)
            local[:3, :3], local[:3, 3] = _rotation(rotation[t]), shift[t]
            c2w[t] = c2w[t] @ local
    return c2w


def intrinsics(size: int, focal: float = FOCAL_FACTOR) -> np.ndarray:
    """K (3,3) in px: focal ``focal`` x width, principal point at the centre."""
    return np.array([[focal * size, 0.0, size / 2.0], [0.0, focal * size, size / 2.0], [0.0, 0.0, 1.0]])


# ---------------------------------------------------------------------------------------------
# Background textures (H, W, 3) float32 in [0, 1]
# ---------------------------------------------------------------------------------------------
def _noise(
    rng: np.random.Generator, shape: tuple[int, int], octaves: int = 6, coarsest: int = 4, persistence: float = 0.6
) -> np.ndarray:
    """(H,W) multi-scale value noise normalised to [0, 1]."""
    out = np.zeros(shape, np.float32)
    amplitude = 1.0
    for o in range(octaves):
        cells = coarsest * 2**o
        grid = rng.random((cells, max(1, cells * shape[1] // shape[0]))).astype(np.float32)
        out += amplitude * cv2.resize(grid, (shape[1], shape[0]), interpolation=cv2.INTER_CUBIC)
        amplitude *= persistence
    low, high = float(out.min()), float(out.max())
    return (out - low) / max(high - low, NORM_FLOOR)


def photo_texture(rng: np.random.Generator, shape: tuple[int, int], brightness: float = 0.45) -> np.ndarray:
    """Photograph-like (H,W,3): noise through a random palette, stripes, blobs, upright blocks
    (trees, buildings) and text-like patches of small dark glyphs."""
    h, w = shape
    palette = rng.uniform(0.05, 1.0, (5, 3)) * np.array([1.0, 0.95, 0.85])
    palette = PALETTE_SATURATION * palette + (1 - PALETTE_SATURATION) * palette.mean(axis=1, keepdims=True)
    field = _noise(rng, shape) * (len(palette) - 1)
    low = np.floor(field).astype(int).clip(0, len(palette) - 2)
    frac = (field - low)[..., None]
    image = palette[low] * (1 - frac) + palette[low + 1] * frac
    image *= (0.6 + 0.8 * _noise(rng, shape, octaves=4, coarsest=32))[..., None]
    yy, xx = np.mgrid[0:h, 0:w]
    for _ in range(6):  # stripes in rectangles
        x0, y0 = rng.integers(0, w - w // 12), rng.integers(0, h - h // 6)
        sl = (slice(y0, y0 + rng.integers(h // 12, h // 4)), slice(x0, x0 + rng.integers(w // 40, w // 12)))
        angle, period = rng.uniform(0, np.pi), rng.uniform(4, 24)
        wave = 0.5 + 0.5 * np.sin(2 * np.pi * (xx[sl] * np.cos(angle) + yy[sl] * np.sin(angle)) / period)
        image[sl] = image[sl] * 0.4 + 0.6 * wave[..., None] * palette[rng.integers(len(palette))]
    for _ in range(40):  # blobs
        centre = (int(rng.integers(0, w)), int(rng.integers(0, h)))
        axes = (int(rng.integers(4, max(5, w // 30))), int(rng.integers(4, max(5, h // 8))))
        cv2.ellipse(
            image,
            centre,
            axes,
            float(rng.uniform(0, 180)),
            0,
            360,
            np.clip(palette[rng.integers(len(palette))] * rng.uniform(0.5, 1.5), 0, 1).tolist(),
            -1,
        )
    for _ in range(25):  # upright blocks
        x0, width = int(rng.integers(0, w)), int(rng.integers(3, w // 60 + 4))
        top = int(rng.integers(h // 4, h - 4))
        cv2.rectangle(image, (x0, top), (x0 + width, h), rng.uniform(0.05, 0.6, 3).tolist(), -1)
    for _ in range(8):  # text-like patches
        x0, y0 = int(rng.integers(0, w - 80)), int(rng.integers(0, h - 40))
        pw, ph = int(rng.integers(30, 80)), int(rng.integers(14, 40))
        cv2.rectangle(image, (x0, y0), (x0 + pw, y0 + ph), rng.uniform(0.7, 1.0, 3).tolist(), -1)
        for row in range(y0 + 3, y0 + ph - 4, 5):
            for col in range(x0 + 2, x0 + pw - 3, 3):
                if rng.random() < 0.7:
                    cv2.rectangle(image, (col, row), (col + 1, row + 2), (0.05, 0.05, 0.08), -1)
    image = image * (brightness / max(float(image.mean()), NORM_FLOOR))
    return np.clip(cv2.GaussianBlur(image.astype(np.float32), (0, 0), 0.6), 0.0, 1.0)


def _bright_regions(rng: np.random.Generator, image: np.ndarray) -> np.ndarray:
    """``image`` with large bright and saturated white regions (sky through gaps, snow, lit walls)."""
    h, w = image.shape[:2]
    out = image.copy()
    out[: h // 3] = np.maximum(out[: h // 3], 0.93)  # bright overcast sky above the horizon band
    for _ in range(14):
        x0, y0 = int(rng.integers(0, w)), int(rng.integers(h // 4, h))
        x1, y1 = x0 + int(rng.integers(w // 40, w // 10)), y0 + int(rng.integers(h // 12, h // 3))
        cv2.rectangle(out, (x0, y0), (x1, y1), [float(rng.uniform(0.9, 1.0))] * 3, -1)
    return np.clip(cv2.GaussianBlur(out, (0, 0), 0.6), 0.0, 1.0)


def _sky(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    """Cylinder texture: a blue-to-pale sky gradient with faint clouds above a band of distant hills."""
    h, w = shape
    y = np.linspace(1.0, 0.0, h)[:, None, None]  # 1 at the top of the texture (CYLINDER_Y[1])
    zenith, horizon = np.array([0.25, 0.45, 0.85]), np.array([0.85, 0.9, 0.95])
    image = horizon + (zenith - horizon) * y**0.7
    image = image + 0.08 * (_noise(rng, shape, octaves=5, coarsest=3) - 0.5)[..., None]
    hills = h - (0.22 * h + 0.08 * h * _noise(rng, (1, w), octaves=5, coarsest=4)[0])  # hill top row per column
    rows = np.arange(h)[:, None]
    land = photo_texture(rng, shape, brightness=0.3) * np.array([0.7, 0.9, 0.6])
    image = np.where((rows >= hills[None, :])[..., None], land, image)
    return np.clip(image.astype(np.float32), 0.0, 1.0)


def _grey(rng: np.random.Generator, shape: tuple[int, int]) -> np.ndarray:
    """A low-contrast texture whose colours stay near the smoke's grey (SMOKE_GREY, +-0.08)."""
    base = photo_texture(rng, shape).mean(axis=-1, keepdims=True)
    tint = 1.0 + 0.04 * rng.normal(size=3)
    base = (base - base.mean()) / max(float(base.std()), NORM_FLOOR)
    return np.clip(SMOKE_GREY + 0.04 * base * tint, 0.0, 1.0).astype(np.float32)


def background_textures(kind: str, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(cylinder texture, ground texture) of a background kind."""
    if kind == "wall":
        wall = np.full(CYLINDER_TEXTURE + (3,), (0.86, 0.84, 0.8), np.float32)
        ground = np.clip(0.76 + 0.03 * (_noise(rng, GROUND_TEXTURE)[..., None] - 0.5), 0, 1) * np.float32([1, 0.98, 0.94])
        return wall, ground.astype(np.float32)
    if kind == "grey":
        return _grey(rng, CYLINDER_TEXTURE), _grey(rng, GROUND_TEXTURE)
    if kind == "sky":
        return _sky(rng, CYLINDER_TEXTURE), photo_texture(rng, GROUND_TEXTURE, brightness=0.35)
    cylinder = photo_texture(rng, CYLINDER_TEXTURE)
    ground = photo_texture(rng, GROUND_TEXTURE, brightness=0.35)
    if kind == "bright":
        cylinder, ground = _bright_regions(rng, cylinder), np.clip(ground * 1.6, 0.0, 1.0)
    return cylinder, ground


# ---------------------------------------------------------------------------------------------
# Background rendering
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Disc:
    """The moving object: centres (T,3), unit normal (3,), in-plane axes (2,3), radius, texture (H,W,3)."""

    centres: np.ndarray
    normal: np.ndarray
    axes: np.ndarray
    radius: float
    texture: np.ndarray


def moving_disc(c2w0: np.ndarray, target_height: float, frames: int, rng: np.random.Generator) -> Disc:
    """A textured disc behind the look-at point as camera 0 sees it, crossing its view left to right."""
    forward = -c2w0[:3, 2]
    forward_flat = forward * np.array([1.0, 0.0, 1.0])
    forward_flat = forward_flat / max(np.linalg.norm(forward_flat), NORM_FLOOR)
    right_flat = np.cross(forward_flat, [0.0, 1.0, 0.0])
    base = np.array([0.0, target_height + 0.1, 0.0]) + DISC_DISTANCE * forward_flat
    travel = np.linspace(-0.5, 0.5, frames)[:, None] * DISC_TRAVEL * right_flat
    texture = photo_texture(rng, DISC_TEXTURE, brightness=0.5)
    return Disc(
        centres=base + travel,
        normal=-forward_flat,
        axes=np.stack([right_flat, [0.0, 1.0, 0.0]]),
        radius=DISC_RADIUS,
        texture=texture,
    )


def _sample(texture: np.ndarray, u: np.ndarray, v: np.ndarray, wrap: bool) -> np.ndarray:
    """Bilinear lookup of texture (H,W,3) at u, v in [0, 1) (u wraps around when ``wrap``, else clamps) -> (N,3)."""
    h, w = texture.shape[:2]
    x = (u % 1.0 if wrap else np.clip(u, 0.0, 1.0)) * w - 0.5
    y = np.clip(v, 0.0, 1.0) * h - 0.5
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    cols = (x0 % w, (x0 + 1) % w) if wrap else (np.clip(x0, 0, w - 1), np.clip(x0 + 1, 0, w - 1))
    r0, r1 = np.clip(y0, 0, h - 1), np.clip(y0 + 1, 0, h - 1)
    top = texture[r0, cols[0]] * (1 - fx) + texture[r0, cols[1]] * fx
    bottom = texture[r1, cols[0]] * (1 - fx) + texture[r1, cols[1]] * fx
    return (top * (1 - fy) + bottom * fy).astype(np.float32)


def cast_background(
    origin: np.ndarray, dirs: np.ndarray, cylinder: np.ndarray, ground: np.ndarray, disc: Disc | None, t: int
) -> tuple[np.ndarray, np.ndarray]:
    """Colours (N,3) and hit distances (N,) along unit rays dirs (N,3) from ``origin`` (3,).

    The nearest of the ground (y = 0), the cylinder (radius CYLINDER_RADIUS, always hit from
    inside) and, at frame ``t``, the disc."""
    dx, dy, dz = dirs.T
    # cylinder: |o_xz + s d_xz| = R, the positive root (the camera is inside)
    a = np.maximum(dx**2 + dz**2, DIRECTION_FLOOR)
    b = origin[0] * dx + origin[2] * dz
    c = origin[0] ** 2 + origin[2] ** 2 - CYLINDER_RADIUS**2
    s_cyl = (-b + np.sqrt(np.maximum(b * b - a * c, 0.0))) / a
    s_ground = np.where(dy < -DIRECTION_FLOOR, -origin[1] / np.where(dy < -DIRECTION_FLOOR, dy, -1.0), FAR_DEPTH)
    on_ground = s_ground < s_cyl
    s = np.where(on_ground, s_ground, s_cyl)
    hit = origin + dirs * s[:, None]
    colour = np.empty((len(dirs), 3), np.float32)
    g = np.flatnonzero(on_ground)
    colour[g] = _sample(ground, (hit[g, 0] / GROUND_HALF + 1) / 2, (hit[g, 2] / GROUND_HALF + 1) / 2, wrap=False)
    cy = np.flatnonzero(~on_ground)
    theta = np.arctan2(hit[cy, 2], hit[cy, 0])
    height = (CYLINDER_Y[1] - hit[cy, 1]) / (CYLINDER_Y[1] - CYLINDER_Y[0])
    colour[cy] = _sample(cylinder, theta / (2 * np.pi) + 0.5, height, wrap=True)
    if disc is not None:
        facing = dirs @ disc.normal
        safe = np.where(np.abs(facing) < DIRECTION_FLOOR, DIRECTION_FLOOR, facing)
        s_disc = ((disc.centres[t] - origin) @ disc.normal) / safe
        local = (origin + dirs * s_disc[:, None] - disc.centres[t]) @ disc.axes.T / disc.radius
        inside = (s_disc > 0) & (s_disc < s) & ((local**2).sum(axis=1) <= 1.0)
        d = np.flatnonzero(inside)
        colour[d] = _sample(disc.texture, (local[d, 0] + 1) / 2, (1 - local[d, 1]) / 2, wrap=False)
        s = np.where(inside, s_disc, s)
    return colour, s


def render_background(
    c2w: np.ndarray, k: np.ndarray, size: int, cylinder: np.ndarray, ground: np.ndarray, disc: Disc | None, t: int
) -> tuple[np.ndarray, np.ndarray]:
    """Clean plate (H,W,3) float32 in [0,1] (supersampled) and world points (H,W,3) at pixel centres."""
    fine = size * BACKGROUND_SUPERSAMPLE
    k_fine = np.diag([BACKGROUND_SUPERSAMPLE, BACKGROUND_SUPERSAMPLE, 1.0]) @ k
    origin = c2w[:3, 3]
    colour, _ = cast_background(origin, camera_rays_gl(c2w, k_fine, pixel_centres(fine, fine)), cylinder, ground, disc, t)
    plate = cv2.resize(colour.reshape(fine, fine, 3), (size, size), interpolation=cv2.INTER_AREA)
    dirs = camera_rays_gl(c2w, k, pixel_centres(size, size))
    _, distance = cast_background(origin, dirs, cylinder, ground, disc, t)
    return plate, (origin + dirs * distance[:, None]).reshape(size, size, 3)


# ---------------------------------------------------------------------------------------------
# Smoke surface for the pointmaps
# ---------------------------------------------------------------------------------------------
def surface_points(
    density: np.ndarray, sigma_scale: float, c2w: np.ndarray, k: np.ndarray, size: int, alpha: np.ndarray, step: float = 0.5
) -> np.ndarray:
    """World points (H,W,3): where each ray's accumulated opacity reaches half its total, NaN where
    ``alpha`` (H,W) is at most SURFACE_ALPHA. Marched as render_density does (trilinear, ``step`` voxels)."""
    out = np.full((size * size, 3), np.nan)
    rays = np.flatnonzero(alpha.ravel() > max(SURFACE_ALPHA, ALPHA_FLOOR))
    if rays.size == 0:
        return out.reshape(size, size, 3)
    shape = np.array(density.shape, np.float64)
    lo = GRID_LO + 0.5 * VOXEL
    hi = lo + (shape - 1.0) * VOXEL
    dirs = camera_rays_gl(c2w, k, pixel_centres(size, size)[rays])
    origin = c2w[:3, 3]
    near, far = ray_box(origin, dirs, lo, hi)
    far = np.maximum(far, near)
    dt = step * VOXEL
    samples = max(1, int(np.ceil((far - near).max() / dt)))
    t = near[:, None] + (np.arange(samples) + 0.5) * dt
    volume = torch.from_numpy(np.ascontiguousarray(density, np.float32))[None, None]
    values = sample_volume(volume, origin, dirs, t, lo, VOXEL, shape - 1.0)[0]
    tau = np.where(t < far[:, None], values, 0.0) * (sigma_scale * dt)
    opacity = -np.expm1(-np.cumsum(tau, axis=1))
    half = 0.5 * np.maximum(opacity[:, -1:], ALPHA_FLOOR)
    first = np.argmax(opacity >= half, axis=1)
    depth = t[np.arange(len(rays)), first]
    out[rays] = origin + dirs * depth[:, None]
    return out.reshape(size, size, 3)


def dust3r_arrays(c2w: np.ndarray, k: np.ndarray, points: np.ndarray, alpha: np.ndarray) -> dict:
    """dust3r.npz's arrays from GT cameras (T,4,4) OpenGL, K, world points (T,H,W,3), opacity (T,H,W)."""
    cv = c2w @ F_FLIP  # OpenGL camera axes -> OpenCV's
    poses = np.linalg.inv(cv[0]) @ cv
    poses[:, :3, 3] *= DUST3R_SCALE
    world_to_first = np.linalg.inv(cv[0])
    pts = (points @ world_to_first[:3, :3].T + world_to_first[:3, 3]) * DUST3R_SCALE
    conf = np.where(
        alpha > SURFACE_ALPHA,
        DUST3R_SMOKE_CONF + DUST3R_SMOKE_CONF_GAIN * alpha,
        np.where(alpha > REFERENCE_ALPHA, DUST3R_FAINT_CONF, DUST3R_BACKGROUND_CONF),
    )
    frames = len(c2w)
    return {
        "poses": poses.astype(np.float32),
        "focals": np.full(frames, k[0, 0], np.float32),
        "pp": np.tile(k[:2, 2], (frames, 1)).astype(np.float32),
        "pts3d": pts.astype(np.float16),
        "conf": conf.astype(np.float16),
    }


# ---------------------------------------------------------------------------------------------
# The scene
# ---------------------------------------------------------------------------------------------
def synthesize(spec: SceneSpec, progress=None) -> Scene:
    """Every array of a synthetic scene (see the module's docstring). ``progress``: optional ``update()`` per frame."""
    rng = np.random.default_rng(spec.seed)
    sim_rng, camera_rng, texture_rng = (np.random.default_rng(s) for s in rng.integers(0, 2**31, 3))
    density = simulate_density(spec, sim_rng)
    c2w = camera_path(spec, camera_rng)
    k = intrinsics(spec.size, spec.focal)
    cylinder, ground = background_textures(spec.background, texture_rng)
    disc = moving_disc(c2w[0], spec.target_height, spec.frames, texture_rng) if spec.background == "moving" else None
    sigma = SIGMA_SCALE[spec.smoke]
    n, size = spec.frames, spec.size
    smoke, alpha, smoke_novel, alpha_novel = (np.zeros((n, size, size), np.float32) for _ in range(4))
    background = np.zeros((n, size, size, 3), np.uint8)
    points = np.zeros((n, size, size, 3))
    for t in range(n):
        smoke[t], alpha[t] = render_density(density[t], GRID_LO, VOXEL, sigma, c2w[t], k, size, size)
        smoke_novel[t], alpha_novel[t] = render_density(density[t], GRID_LO, VOXEL, sigma, c2w[0], k, size, size)
        plate, back_points = render_background(c2w[t], k, size, cylinder, ground, disc, t)
        background[t] = np.round(np.clip(plate, 0.0, 1.0) * 255.0).astype(np.uint8)
        surface = surface_points(density[t], sigma, c2w[t], k, size, alpha[t])
        points[t] = np.where(np.isnan(surface), back_points, surface)
        if progress is not None:
            progress.update()
    stored = {
        name: a.astype(np.float16)
        for name, a in (
            ("smoke_input", smoke),
            ("alpha_input", alpha),
            ("smoke_novel", smoke_novel),
            ("alpha_novel", alpha_novel),
        )
    }
    s, a = (stored[name].astype(np.float32) for name in ("smoke_input", "alpha_input"))
    frames = s[..., None] + (1.0 - a[..., None]) * (background.astype(np.float32) / 255.0)
    video = np.round(np.clip(frames, 0.0, 1.0) * 255.0).astype(np.uint8)
    gt = {
        "video": video,
        **stored,
        "background": background,
        "K": k,
        "c2w": c2w,
        "density": density.astype(np.float16),
        "grid_lo": GRID_LO.copy(),
        "voxel": np.float64(VOXEL),
        "sigma_scale": np.float64(sigma),
    }
    return Scene(
        gt=gt, dust3r=dust3r_arrays(c2w, k, points, a), video=video, reference_mask=a[spec.reference_frame] > REFERENCE_ALPHA
    )
