"""Test scenes of Principled BSDF materials (built with bpy alone, Blender 3.4 and 4.5, factory
startup).

Kept apart from scenes.py, as world_scenes.py is: the Cycles references are cached under a
hash of the file that builds their scene, so a scene added here leaves the references of the
other files' scenes as they are. The geometry and lights are scenes.py's. Each
``build_<name>(resolution)`` returns an ``info`` dict as scenes.py's builders do.

The Principled BSDF's inputs differ between 3.x and 4.x (Specular against Specular IOR Level,
Emission against Emission Color); ``principled`` sets them by bpy.app.version.
"""

import bpy

import scenes


def principled(name, color, roughness=0.5, metallic=0.0, specular=0.5):
    """A material that is a single Principled BSDF: base colour, roughness, metallic, and
    the specular amount in each version's terms (3.x Specular, 4.x Specular IOR Level; 0.5
    is each version's default, 0 no dielectric specular in either)."""
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    mat.diffuse_color = (*color, 1.0)
    nodes = mat.node_tree.nodes
    nodes.clear()
    bsdf = nodes.new("ShaderNodeBsdfPrincipled")
    bsdf.inputs["Base Color"].default_value = (*color, 1.0)
    bsdf.inputs["Roughness"].default_value = roughness
    bsdf.inputs["Metallic"].default_value = metallic
    if bpy.app.version >= (4, 0, 0):
        bsdf.inputs["Specular IOR Level"].default_value = specular
    else:
        bsdf.inputs["Specular"].default_value = specular
    output = nodes.new("ShaderNodeOutputMaterial")
    mat.node_tree.links.new(bsdf.outputs["BSDF"], output.inputs["Surface"])
    return mat


def build_cornell_principled(resolution):
    """scenes.py's Cornell box under its spot, every surface a Principled BSDF of roughness 1
    with no specular: what remains is each version's Principled diffuse (Burley's, with its
    retro-reflection, in 3.x; Lambert's in 4.x)."""
    info = scenes.build_cornell_spot(resolution)
    swap = {m.name: principled(f"P{m.name}", tuple(m.diffuse_color[:3]), roughness=1.0,
                               specular=0.0)
            for m in list(bpy.data.materials)}
    for ob in bpy.data.objects:
        if ob.type == "MESH":
            ob.data.materials[0] = swap[ob.data.materials[0].name]
    return info


# The spheres' grid: roughness by column, metallic by row (top row metal), each sphere in its
# own cell of the image (3 x 2 cells), so that a test can cut the image into them.
SPHERE_ROUGHNESS = (0.2, 0.5, 0.8)
SPHERE_METALLIC = (1.0, 0.0)  # top row, bottom row
SPHERE_COLOR = (0.8, 0.45, 0.2)
SPHERE_RADIUS = 0.9
SPHERE_STEP = 2.2
LIGHT_FROM = (-3.0, -6.0, 5.0)


def _spheres(resolution):
    """Six smooth Principled spheres (each version's default Specular, IOR and distribution)
    in front of a black world, seen by an orthographic camera along +y."""
    scenes.clear_scene(resolution)
    for row, metallic in enumerate(SPHERE_METALLIC):
        for col, roughness in enumerate(SPHERE_ROUGHNESS):
            mat = principled(f"R{roughness}M{metallic}", SPHERE_COLOR, roughness=roughness,
                             metallic=metallic)
            bpy.ops.mesh.primitive_uv_sphere_add(
                segments=96, ring_count=48, radius=SPHERE_RADIUS,
                location=((col - 1) * SPHERE_STEP, 0.0, (0.5 - row) * SPHERE_STEP))
            bpy.ops.object.shade_smooth()
            obj = bpy.context.active_object
            obj.data.materials.append(mat)
    scenes.camera((0.0, -10.0, 0.0), (0.0, 0.0, 0.0), ortho_scale=3 * SPHERE_STEP)
    return {"regions": {}, "cells": [3, 2]}


def build_spheres_spot(resolution):
    """The spheres under a spot from the upper left, in front (hard: radius 0)."""
    info = _spheres(resolution)
    scenes.light("SPOT", LIGHT_FROM, target=(0.0, 0.0, 0.0), energy=2500.0, radius=0.0,
                 spot_size=1.2, spot_blend=0.1)
    return info


def build_spheres_sun(resolution):
    """The spheres under a sun from the same direction (angle 0), 3 W/m^2."""
    info = _spheres(resolution)
    scenes.light("SUN", LIGHT_FROM, target=(0.0, 0.0, 0.0), energy=3.0, radius=0.0)
    return info


BUILDERS = {name[len("build_"):]: fn for name, fn in globals().items()
            if name.startswith("build_") and callable(fn)}
