"""Test scenes lit by the world (built with bpy alone, Blender 3.4 and 4.5, factory startup).

Kept apart from scenes.py: the Cycles references are cached under a hash of the file that
builds their scene, and a scene added here leaves the references of scenes.py's scenes as they
are. The helpers (materials, quads, cameras) are scenes.py's. Each ``build_<name>(resolution)``
returns an ``info`` dict as scenes.py's builders do.
"""

import math

import bpy

import scenes


def world_colour(color, strength):
    """The world as one Background shader of a constant colour and strength."""
    world = bpy.context.scene.world
    background = next(n for n in world.node_tree.nodes if n.bl_idname == "ShaderNodeBackground")
    background.inputs["Color"].default_value = (*color, 1.0)
    background.inputs["Strength"].default_value = strength
    return world


def suzanne(name, location, rotation_deg, size, material):
    """Blender's monkey head (flat-shaded, as it is added), its own mesh."""
    bpy.ops.mesh.primitive_monkey_add(size=size, location=location,
                                      rotation=tuple(math.radians(a) for a in rotation_deg))
    obj = bpy.context.active_object
    obj.name = name
    obj.data.materials.clear()
    obj.data.materials.append(material)
    return obj


def build_world_suzanne(resolution):
    """Suzanne on a 10 m white plane under a constant white world of strength 1: every surface
    is lit by the sky it sees, the plane darker where Suzanne hides the sky (under her chin, in
    her shadow's ring)."""
    scenes.clear_scene(resolution)
    world_colour((1.0, 1.0, 1.0), 1.0)
    white = scenes.diffuse("White", scenes.WHITE)
    orange = scenes.diffuse("Orange", (0.8, 0.45, 0.15))
    scenes.quad("Plane", scenes._rect_z(0.0, -5.0, 5.0, -5.0, 5.0), white, (0, 0, 1))
    # Tilted forward and turned, so that a mirrored image would not match; resting a little
    # into the plane, so that her chin touches it.
    suzanne("Suzanne", (0.1, 0.0, 0.72), (-20.0, 0.0, 25.0), 1.6, orange)
    scenes.camera((2.2, -3.6, 2.4), (0.0, 0.1, 0.45), angle_deg=45.0)
    return {"regions": {"plane_near": scenes._rect_z(0.0, -1.5, 1.5, -2.6, -1.2)},
            "world": (1.0, 1.0, 1.0)}


BUILDERS = {name[len("build_"):]: fn for name, fn in globals().items()
            if name.startswith("build_") and callable(fn)}
