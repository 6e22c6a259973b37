"""Test scenes under the Sky Texture node's Nishita and Preetham skies (built with bpy alone, Blender 3.4 and
4.5, factory startup).

A file of its own, like world_scenes.py (whose Suzanne it uses): the Cycles references are
cached under a hash of the file that builds their scene, and these scenes leave the
references of the others as they are. Each ``build_<name>(resolution)`` returns an ``info``
dict as scenes.py's builders do.
"""

import math

import bpy

import scenes
from world_scenes import suzanne

# The sky of the scenes: Nishita with its defaults (air, dust and ozone densities 1, sea
# level, the sun's disc 0.545 degrees), the sun 30 degrees high, turned 120 degrees (behind the
# camera on its right: Suzanne's shadow falls on the plane in view). The Background's
# strength keeps the sunlit plane near 1 in linear terms (the sun's disc alone gives about
# 140 W/m^2 facing it).
SKY = {"sun_elevation_deg": 30.0, "sun_rotation_deg": 120.0, "strength": 0.05,
       "strength_no_sun": 0.5}


def world_sky(sun_disc, strength):
    """The world as a Background shader lit by a Nishita Sky Texture (SKY's sun)."""
    world = bpy.context.scene.world
    nodes, links = world.node_tree.nodes, world.node_tree.links
    background = next(n for n in nodes if n.bl_idname == "ShaderNodeBackground")
    background.inputs["Strength"].default_value = strength
    sky = nodes.new("ShaderNodeTexSky")
    sky.sky_type = "NISHITA"
    sky.sun_disc = sun_disc
    sky.sun_elevation = math.radians(SKY["sun_elevation_deg"])
    sky.sun_rotation = math.radians(SKY["sun_rotation_deg"])
    links.new(sky.outputs["Color"], background.inputs["Color"])
    return world


def _suzanne_on_plane(resolution):
    """world_scenes.py's Suzanne and plane, seen lower than there: the sky above the horizon
    in the top of the view, the ground's fade below it beyond the plane."""
    scenes.clear_scene(resolution)
    white = scenes.diffuse("White", scenes.WHITE)
    orange = scenes.diffuse("Orange", (0.8, 0.45, 0.15))
    scenes.quad("Plane", scenes._rect_z(0.0, -5.0, 5.0, -5.0, 5.0), white, (0, 0, 1))
    suzanne("Suzanne", (0.1, 0.0, 0.72), (-20.0, 0.0, 25.0), 1.6, orange)
    scenes.camera((3.0, -4.6, 1.7), (0.0, 0.2, 0.7), angle_deg=50.0)
    return {"regions": {"plane_near": scenes._rect_z(0.0, -1.5, 1.5, -2.6, -1.2)}}


def build_sky_suzanne(resolution):
    """Suzanne on a plane under the Nishita sky and its sun: the sun's sharp shadow beside the
    sky's soft one, the sky seen above the horizon."""
    info = _suzanne_on_plane(resolution)
    world_sky(True, SKY["strength"])
    return dict(info, sky=SKY)


def build_sky_suzanne_no_sun(resolution):
    """The same under the sky without its sun disc: the sky's light alone (brighter and bluer
    toward the sun, dim toward the zenith)."""
    info = _suzanne_on_plane(resolution)
    world_sky(False, SKY["strength_no_sun"])
    return dict(info, sky=SKY)


def build_sky_suzanne_preetham(resolution):
    """The same under a Preetham sky (turbidity 3) with the sun where SKY's is: a soft sky,
    brighter toward the sun, lit below the horizon too, and no disc."""
    info = _suzanne_on_plane(resolution)
    world_sky(False, 1.0)
    sky = next(n for n in bpy.context.scene.world.node_tree.nodes
               if n.bl_idname == "ShaderNodeTexSky")
    sky.sky_type = "PREETHAM"
    e, r = math.radians(SKY["sun_elevation_deg"]), math.radians(SKY["sun_rotation_deg"])
    sky.sun_direction = (math.cos(e) * math.sin(r), math.cos(e) * math.cos(r), math.sin(e))
    sky.turbidity = 3.0
    return dict(info, sky=SKY)


BUILDERS = {name[len("build_"):]: fn for name, fn in globals().items()
            if name.startswith("build_") and callable(fn)}
