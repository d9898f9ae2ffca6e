"""Presets: bundles of stage settings a scene picks with one key, ``scenes.NAME.preset``.

Each preset maps a stage section to the settings it replaces; ``default`` replaces none. A
scene's preset sits over the stage sections' defaults and under what the config writes itself
(:func:`wildsmoke.config.scene_section`). The schema's ``$defs.preset`` lists these names.

Made for the accuracy-time trade-off of scenes of our own (bench/tradeoff_own.yaml: seeds 301
and 302, light and dense smoke), where each knob is also halved on its own: ``fast`` takes every
knob that costs time in proportion (fine-tuning steps, particle steps and copies, generated
views, PBF iterations) to a quarter or less of the default, ``best`` doubles the particle
stages' steps. Each preset is measured as a point of its own there and on the development
scenes: bench/results/tradeoff.md.
"""

PRESETS: dict[str, dict[str, dict]] = {
    "fast": {
        "dehaze": {"iterations": 40, "flip_average": False},
        "views": {"offsets": [-20, 20]},
        "physical": {"first_frame_iterations": 50, "iterations_per_frame": 5, "pbf": {"solver_iterations": 5}},
        "visual": {"first_frame_iterations": 75, "iterations_per_frame": 10, "copies_per_point": 4},
    },
    "default": {},
    "best": {
        "physical": {"first_frame_iterations": 400, "iterations_per_frame": 40},
        "visual": {"first_frame_iterations": 600, "iterations_per_frame": 80},
    },
}
