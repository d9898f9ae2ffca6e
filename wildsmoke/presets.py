"""Presets: bundles of stage settings a scene picks with one key, ``scenes.NAME.preset``.

Each preset maps a stage section to the settings it replaces; ``default`` replaces none. A
scene's preset sits over the stage sections' defaults and under what the config writes itself
(:func:`wildsmoke.config.scene_section`). The schema's ``$defs.preset`` lists these names.
"""

PRESETS: dict[str, dict[str, dict]] = {
    "default": {},
}
