"""The RSM settings a user sets (``scene.rsm``, ``light.rsm``) and their mapping to the core's
settings dict.

Defaults live in one place, the C core (``core.DEFAULT_SETTINGS``); this module only reads them.
The quality presets live in ``presets.json`` (written by bench/accuracy_vs_time.py), read by
``presets.py``: ``scene.rsm.preset`` is not stored, it is whichever preset the settings match
(Custom when none), and choosing one sets its settings.
"""

import math

import bpy
import numpy as np
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty

from . import core, presets

_DEFAULTS = core.DEFAULT_SETTINGS

# Enum identifier <-> the core's integer value of the "weighting" setting.
WEIGHTING_VALUES = {'CONSISTENT': 0, 'PAPER': 1, 'MIXTURE': 2}
_WEIGHTING_NAMES = {value: name for name, value in WEIGHTING_VALUES.items()}
# Enum identifier <-> the core's integer value of the "visibility" setting.
VISIBILITY_VALUES = {'NONE': 0, 'SAMPLED': 1, 'ALL': 2}
_VISIBILITY_NAMES = {value: name for name, value in VISIBILITY_VALUES.items()}
# Enum properties of scene.rsm and their identifier -> core value maps.
_ENUM_VALUES = {"weighting": WEIGHTING_VALUES, "visibility": VISIBILITY_VALUES}


_PRESET_ITEMS = presets.enum_items()
_PRESET_VALUE = {ident: value for ident, _name, _desc, value in _PRESET_ITEMS}
_PRESET_IDENT = {value: ident for ident, value in _PRESET_VALUE.items()}


def _get_preset(self):
    return _PRESET_VALUE[presets.matching(self)]


def _set_preset(self, value):
    presets.apply(self, _PRESET_IDENT[value])


class RSMSceneSettings(bpy.types.PropertyGroup):
    preset: EnumProperty(
        name="Quality",
        description="Settings measured against Cycles (bench/accuracy_vs_time.py), each the "
                    "fastest for its error. Sets samples, gather samples, map size, "
                    "interpolation and radius; Custom once one of them is changed",
        items=_PRESET_ITEMS, get=_get_preset, set=_set_preset, options=set())
    # Hard limits are the ranges the core accepts (csrc/rsm_validate.c), soft ones the useful.
    aa_samples: IntProperty(
        name="Samples",
        description="Anti-aliasing samples per pixel. Render time of every stage that shades "
                    "pixels grows in proportion",
        default=_DEFAULTS["aa_samples"], min=1, max=256, soft_max=64)
    seed: IntProperty(
        name="Seed",
        description="Seed of the per-pixel sampling patterns (anti-aliasing and gather), as "
                    "Cycles' Seed: another value gives another noise pattern, the same value "
                    "the same pixels",
        default=_DEFAULTS["seed"], min=0, max=2**31 - 1)
    indirect: BoolProperty(
        name="Indirect",
        description="One bounce of indirect diffuse light gathered from the reflective shadow "
                    "maps. Off: direct light only, and the gather cost goes away",
        default=bool(_DEFAULTS["indirect"]))
    samples: IntProperty(
        name="Gather Samples",
        description="Reflective shadow map texels gathered per shaded point for indirect "
                    "light. Gather time grows in proportion; fewer samples give more noise",
        default=_DEFAULTS["samples"], min=1, max=65536, soft_max=2000)
    radius: FloatProperty(
        name="Radius",
        description="Gather radius as a fraction of the reflective shadow map's width. Larger "
                    "reaches light from farther away at the same cost, with more noise",
        default=_DEFAULTS["radius"], min=0.001, max=1.5, subtype='FACTOR')
    map_size: IntProperty(
        name="Map Size",
        description="Reflective shadow map texels per side, per light (a point light has six "
                    "such maps). Memory and the time to render the maps grow with its square",
        default=_DEFAULTS["map_size"], min=16, max=8192, soft_max=1024)
    shadow_map_size: IntProperty(
        name="Shadow Map Size",
        description="Shadow map texels per side, per light, for direct shadows. Sharper "
                    "shadows; memory and the time to render the maps grow with its square",
        default=_DEFAULTS["shadow_map_size"], min=16, max=8192, soft_max=4096)
    interpolation: BoolProperty(
        name="Interpolation",
        description="Gather indirect light on a coarse grid of pixels and interpolate it "
                    "where neighbours agree in position and normal. Much faster gathers; can "
                    "blur small indirect detail",
        default=bool(_DEFAULTS["interpolation"]))
    interp_step: IntProperty(
        name="Step",
        description="Spacing in pixels of the coarse interpolation grid, for images up to "
                    "960 pixels on their longer side; a larger image's grid is spaced in "
                    "proportion (8 pixels at 1920 x 1080), as dense in the scene as at 960. "
                    "Larger gathers fewer grid points but leaves more pixels to gather on their "
                    "own where neighbours disagree, so it is not always faster (the stats line "
                    "shows the share interpolated and the spacing used); larger blurs more "
                    "indirect detail",
        default=_DEFAULTS["interp_step"], min=1, max=64, soft_max=16, subtype='PIXEL')
    weighting: EnumProperty(
        name="Weighting",
        description="How the gather weights its samples. Both cost the same",
        items=(
            ('CONSISTENT', "Consistent",
             "Samples uniform in distance, with weights that converge to the sum over all "
             "texels as samples grow", 0),
            ('PAPER', "Paper",
             "The original paper's squared weights: biased, for comparison with it", 1),
            ('MIXTURE', "Near and Far",
             "Half the samples uniform in distance, half denser near the shaded point, weighted "
             "as one mixture: converges like Consistent, with less noise where lit surfaces "
             "are close (corners, contact)", 2),
        ),
        default=_WEIGHTING_NAMES[_DEFAULTS["weighting"]])
    visibility: EnumProperty(
        name="Visibility",
        description="Whether bounce light is blocked by what stands between the surface it "
                    "leaves and the surface it reaches (ray-traced). Without it light leaks "
                    "through walls and into corners",
        items=(
            ('NONE', "None",
             "Every lit surface lights every surface facing it, as in the original paper: "
             "fastest, but light leaks through walls", 0),
            ('SAMPLED', "Sampled",
             "Rays toward a share of the gather samples, chosen by how much light each brings "
             "(Visibility Rays per shaded point)", 1),
            ('ALL', "All Samples",
             "A ray toward every gather sample: the reference, slowest", 2),
        ),
        default=_VISIBILITY_NAMES[_DEFAULTS["visibility"]])
    bounces: IntProperty(
        name="Bounces",
        description="Diffuse bounces at most, as Cycles' Light Paths > Max Bounces > Diffuse: "
                    "light that has bounced once lights the scene again from points spread "
                    "over every surface. The render stops sooner where a further bounce "
                    "cannot change a displayed pixel (a scene open to the sky, dark "
                    "materials); the stats line says how many ran",
        default=4, min=1, max=16, soft_max=8)
    bounce_points: IntProperty(
        name="Bounce Points",
        description="Points spread over every surface that carry the light of the bounces "
                    "after the first. More follow it into smaller corners; the gather's time "
                    "grows in proportion",
        default=_DEFAULTS["bounce_points"], min=1, max=1 << 20, soft_min=64, soft_max=8192)
    visibility_rays: IntProperty(
        name="Visibility Rays",
        description="Rays traced per shaded point for the visibility of its bounce light. "
                    "More rays give less noise where light is partly blocked; time grows in "
                    "proportion",
        default=_DEFAULTS["visibility_rays"], min=1, max=4096, soft_max=256)
    world_samples: IntProperty(
        name="World Rays",
        description="Rays toward the world per point where its light is evaluated (the "
                    "interpolation grid's nodes, and pixels between nodes that disagree), for "
                    "the world's shadows. More rays give less noise where the sky is partly "
                    "hidden; time grows in proportion",
        default=_DEFAULTS["world_samples"], min=1, max=4096, soft_max=1024)
    emitter_samples: IntProperty(
        name="Emitter Samples",
        description="Points on emissive surfaces (meshes whose material emits) per point where "
                    "their light on other surfaces is evaluated (the interpolation grid's nodes, "
                    "and pixels between nodes that disagree), for their soft shadows. More give "
                    "less noise; time grows in proportion",
        default=_DEFAULTS["emitter_samples"], min=1, max=4096, soft_max=1024)


class RSMLightSettings(bpy.types.PropertyGroup):
    use_rsm: BoolProperty(
        name="Bounce Light",
        description="Give this light a reflective shadow map, so that its light bounces once "
                    "off the scene. Off: direct light only, and the time and memory of its "
                    "map and its share of the gather go away",
        default=True)
    map_size: IntProperty(
        name="Map Size",
        description="Reflective shadow map texels per side for this light; 0 uses the scene's "
                    "Map Size (Light Paths > Indirect). Memory and the time to render the map "
                    "grow with its square",
        default=0, min=0, max=8192, soft_max=1024)


# scene.rsm attribute -> the core setting it fills (the same name for all of them).
USER_SETTINGS = ("aa_samples", "seed", "indirect", "samples", "radius", "map_size",
                 "shadow_map_size", "interpolation", "interp_step", "weighting", "visibility",
                 "visibility_rays", "world_samples", "emitter_samples", "bounces",
                 "bounce_points")


def render_threads(render):
    """The core's thread count from Blender's Performance > Threads (as Cycles reads it):
    0, all cores, for Auto-Detect."""
    return 0 if render.threads_mode == 'AUTO' else render.threads


def light_fields(light):
    """The core's per-light RSM columns for a light datablock (light.rsm)."""
    settings = getattr(light, "rsm", None)
    if settings is None:
        return {}
    return {"use_rsm": float(settings.use_rsm), "map_size": float(settings.map_size)}


def render_size(render):
    """Final image size in pixels, as Blender computes it (integer percentage scaling)."""
    scale = render.resolution_percentage
    return render.resolution_x * scale // 100, render.resolution_y * scale // 100


def border_region(render, width, height):
    """Pixels (x0, y0, x1, y1) of the full frame that Blender's render result covers.

    With a render border the result holds only the border's pixels, counted from the bottom
    left; Blender computes them as float32 products truncated to int.
    """
    if not render.use_border:
        return 0, 0, width, height
    f32 = np.float32
    return (int(f32(render.border_min_x) * f32(width)), int(f32(render.border_min_y) * f32(height)),
            int(f32(render.border_max_x) * f32(width)), int(f32(render.border_max_y) * f32(height)))


def settings_from_scene(scene):
    """scene.rsm and scene.render -> the core's settings dict (keys of core.DEFAULT_SETTINGS).

    Raises ValueError naming the property when a value is not a finite number (a driver or a
    script can put NaN or infinity into a float property).
    """
    rsm = scene.rsm
    settings = dict(_DEFAULTS)
    width, height = render_size(scene.render)
    settings.update(width=width, height=height,
                    film_transparent=int(scene.render.film_transparent),
                    threads=render_threads(scene.render))
    for name in USER_SETTINGS:
        value = getattr(rsm, name)
        if name in _ENUM_VALUES:
            value = _ENUM_VALUES[name][value]
        elif isinstance(value, bool):
            value = int(value)  # the core's switches are ints
        elif isinstance(value, float) and not math.isfinite(value):
            label = rsm.bl_rna.properties[name].name
            raise ValueError(f"RSM setting '{label}' (scene.rsm.{name}) is {value}: "
                             "it must be a finite number")
        settings[name] = value
    # The plan skips a bounce that cannot change a displayed pixel: the core's threshold is for
    # exposure 0, and each stop of the view's exposure makes a display step half as much light.
    exposure = scene.view_settings.exposure
    if math.isfinite(exposure):
        settings["prune_radiance"] = _DEFAULTS["prune_radiance"] * 2.0 ** -min(max(exposure, -32.0), 32.0)
    return settings


def register():
    bpy.utils.register_class(RSMSceneSettings)
    bpy.utils.register_class(RSMLightSettings)
    bpy.types.Scene.rsm = PointerProperty(type=RSMSceneSettings, name="RSM Render",
                                          description="RSM Render settings")
    bpy.types.Light.rsm = PointerProperty(type=RSMLightSettings, name="RSM Render",
                                          description="RSM Render settings of this light")


def unregister():
    del bpy.types.Light.rsm
    del bpy.types.Scene.rsm
    bpy.utils.unregister_class(RSMLightSettings)
    bpy.utils.unregister_class(RSMSceneSettings)
