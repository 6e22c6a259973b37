"""Test scenes of shading normals and alpha (built with bpy alone, Blender 3.4 and 4.5, factory
startup): normal-mapped and bump-mapped materials, and alpha-masked cards that cast patterned
shadows. The textures are generated here with numpy (images held in memory), so the scenes
need no asset.

Kept apart from scenes.py and material_scenes.py, as those are apart from each other: the
Cycles references are cached under a hash of the file that builds their scene. Each
``build_<name>(resolution)`` returns an ``info`` dict as scenes.py's builders do.
"""

import bpy
import numpy as np

import scenes

TEXTURE_SIZE = 256
# The relief: bumps of height BUMP_HEIGHT (in UV units' metres over a 1 m tile) in a grid of
# BUMP_CELLS per side of the texture.
BUMP_CELLS = 4


def _image(name, rgba, non_color=True):
    """A float image of (H, W, 4) linear values, row 0 at the bottom, held in memory (Cycles
    and the add-on read its buffer)."""
    h, w = rgba.shape[:2]
    image = bpy.data.images.new(name, width=w, height=h, alpha=True, float_buffer=True)
    if non_color:
        image.colorspace_settings.name = "Non-Color"
    image.pixels.foreach_set(np.ascontiguousarray(rgba, dtype=np.float32).reshape(-1))
    image.update()
    return image


def height_field(n=TEXTURE_SIZE, cells=BUMP_CELLS):
    """A smooth field of round bumps in [0, 1], periodic over the texture."""
    t = (np.arange(n) + 0.5) / n
    u, v = np.meshgrid(t, t)  # u across (x), v up (rows)
    return (0.5 - 0.25 * np.cos(2 * np.pi * cells * u) - 0.25 * np.cos(2 * np.pi * cells * v)
            + 0.1 * np.sin(2 * np.pi * (u + 2 * v)))


def normal_map_pixels(amplitude=0.08, n=TEXTURE_SIZE):
    """The tangent-space normal map of height_field x amplitude over a unit tile (x along +u,
    y along +v), encoded as (n + 1) / 2."""
    h = height_field(n) * amplitude
    dh_du = (np.roll(h, -1, axis=1) - np.roll(h, 1, axis=1)) * (n / 2.0)
    dh_dv = (np.roll(h, -1, axis=0) - np.roll(h, 1, axis=0)) * (n / 2.0)
    normal = np.stack([-dh_du, -dh_dv, np.ones_like(h)], axis=-1)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    return np.concatenate([(normal + 1.0) / 2.0, np.ones(h.shape + (1,))], axis=-1)


def _material(name, kind, color, roughness=0.5):
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    nodes = mat.node_tree.nodes
    nodes.clear()
    bsdf = nodes.new(kind)
    bsdf.inputs["Color" if kind == "ShaderNodeBsdfDiffuse" else "Base Color"].default_value = \
        (*color, 1.0)
    if "Roughness" in bsdf.inputs:  # the Diffuse BSDF's is Oren-Nayar's: 0, Lambert's
        bsdf.inputs["Roughness"].default_value = 0.0 if kind == "ShaderNodeBsdfDiffuse" else roughness
    output = nodes.new("ShaderNodeOutputMaterial")
    mat.node_tree.links.new(bsdf.outputs[0], output.inputs["Surface"])
    return mat, bsdf


def _image_node(mat, image, interpolation="Linear"):
    tex = mat.node_tree.nodes.new("ShaderNodeTexImage")
    tex.image = image
    tex.interpolation = interpolation
    return tex


def normal_mapped(name, kind, color, image, strength=1.0, roughness=0.5):
    """A BSDF whose Normal is a tangent-space Normal Map of `image` (the active UV map)."""
    mat, bsdf = _material(name, kind, color, roughness)
    tex = _image_node(mat, image)
    nmap = mat.node_tree.nodes.new("ShaderNodeNormalMap")
    nmap.space = "TANGENT"
    nmap.inputs["Strength"].default_value = strength
    links = mat.node_tree.links
    links.new(tex.outputs["Color"], nmap.inputs["Color"])
    links.new(nmap.outputs["Normal"], bsdf.inputs["Normal"])
    return mat


def bump_mapped(name, kind, color, image, strength=1.0, distance=0.1, invert=False):
    """A BSDF whose Normal is a Bump node over `image`'s colour as the height."""
    mat, bsdf = _material(name, kind, color, 1.0)
    tex = _image_node(mat, image)
    bump = mat.node_tree.nodes.new("ShaderNodeBump")
    bump.invert = invert
    bump.inputs["Strength"].default_value = strength
    bump.inputs["Distance"].default_value = distance
    links = mat.node_tree.links
    links.new(tex.outputs["Color"], bump.inputs["Height"])
    links.new(bump.outputs["Normal"], bsdf.inputs["Normal"])
    return mat


def grid_object(name, size, cuts, location, material, rotation_z=0.0):
    """A subdivided square plane (UVs over [0, 1]) at `location`, turned by rotation_z."""
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=cuts, y_subdivisions=cuts, size=size,
                                    location=location, rotation=(0.0, 0.0, rotation_z))
    obj = bpy.context.active_object
    obj.name = name
    obj.data.materials.append(material)
    return obj


def _relief_floor(resolution):
    scenes.clear_scene(resolution)
    scenes.camera((0.0, -7.0, 6.0), (0.0, 0.0, 0.0), angle_deg=45.0)


def build_relief_normal(resolution):
    """Four tiles with the generated tangent-space normal map (two Diffuse, two Principled; one
    turned by 90 degrees, one mirrored in u, one at Strength 0.5) and a smooth normal-mapped
    sphere, under a low sun and a spot: direct light."""
    _relief_floor(resolution)
    image = _image("relief_normal", normal_map_pixels())
    tiles = (
        ("NDiffuse", "ShaderNodeBsdfDiffuse", (0.8, 0.8, 0.8), 1.0, (-1.6, -1.6, 0.0), 0.0),
        ("NTurned", "ShaderNodeBsdfDiffuse", (0.7, 0.5, 0.3), 1.0, (1.6, -1.6, 0.0), 1.5708),
        ("NPrincipled", "ShaderNodeBsdfPrincipled", (0.6, 0.7, 0.8), 1.0, (-1.6, 1.6, 0.0), 0.0),
        ("NHalf", "ShaderNodeBsdfPrincipled", (0.8, 0.6, 0.6), 0.5, (1.6, 1.6, 0.0), 0.0),
    )
    for name, kind, color, strength, location, turn in tiles:
        mat = normal_mapped(name, kind, color, image, strength, roughness=0.6)
        obj = grid_object(name, 3.0, 8, location, mat, turn)
        if name == "NHalf":  # mirrored UVs: the bitangent sign flips
            uv = obj.data.uv_layers.active.data
            for loop in uv:
                loop.uv = (1.0 - loop.uv[0], loop.uv[1])
    mat = normal_mapped("NSphere", "ShaderNodeBsdfDiffuse", (0.8, 0.8, 0.8), image, 1.0)
    bpy.ops.mesh.primitive_uv_sphere_add(segments=64, ring_count=32, radius=0.7,
                                         location=(0.0, 0.0, 0.7))
    bpy.ops.object.shade_smooth()
    bpy.context.active_object.data.materials.append(mat)
    scenes.light("SUN", (-5.0, -2.0, 3.0), target=(0.0, 0.0, 0.0), energy=3.0)
    scenes.light("SPOT", (3.0, -3.0, 5.0), target=(0.0, 0.0, 0.0), energy=800.0,
                 spot_size=1.6, spot_blend=0.2)
    return {"regions": {}}


def build_relief_bump(resolution):
    """Two tiles with a Bump over the generated height (one inverted, one at Strength 0.5)
    under a low sun: direct light."""
    _relief_floor(resolution)
    image = _image("relief_height", np.concatenate(
        [np.repeat(height_field()[..., None], 3, axis=-1),
         np.ones((TEXTURE_SIZE, TEXTURE_SIZE, 1))], axis=-1))
    for name, location, strength, invert in (("BPlain", (-1.6, 0.0, 0.0), 1.0, False),
                                              ("BInvert", (1.6, 0.0, 0.0), 0.5, True)):
        mat = bump_mapped(name, "ShaderNodeBsdfDiffuse", (0.8, 0.8, 0.8), image, strength,
                          distance=0.08, invert=invert)
        grid_object(name, 3.0, 8, location, mat)
    scenes.light("SUN", (-5.0, -2.0, 3.0), target=(0.0, 0.0, 0.0), energy=3.0)
    return {"regions": {}}


def alpha_mask_pixels(n=TEXTURE_SIZE):
    """RGBA of a leaf-like mask: discs on a grid (alpha 1 inside, 0 outside) and a band of
    alpha 0.5 across the middle; the colour a green gradient."""
    t = (np.arange(n) + 0.5) / n
    u, v = np.meshgrid(t, t)
    cell = 5
    du, dv = (u * cell) % 1.0 - 0.5, (v * cell) % 1.0 - 0.5
    alpha = (np.hypot(du, dv) < 0.35).astype(np.float64)
    alpha[(v > 0.45) & (v < 0.55)] = 0.5
    rgb = np.stack([0.2 + 0.3 * u, 0.6 + 0.2 * v, 0.2 + 0.0 * u], axis=-1)
    return np.concatenate([rgb, alpha[..., None]], axis=-1)


def build_relief_alpha(resolution):
    """A floor, a card with an image's alpha through a Mix of a Transparent BSDF and a
    Principled BSDF, and a card of Principled Alpha 0.5, both above the floor under a sun: the
    camera sees through them and their shadows are patterned and halved; direct light."""
    _relief_floor(resolution)
    floor, _ = _material("AFloor", "ShaderNodeBsdfDiffuse", (0.8, 0.8, 0.8))
    grid_object("AFloor", 8.0, 1, (0.0, 0.0, 0.0), floor)
    mat, bsdf = _material("ALeaf", "ShaderNodeBsdfPrincipled", (0.3, 0.7, 0.2), 0.7)
    nodes, links = mat.node_tree.nodes, mat.node_tree.links
    tex = _image_node(mat, _image("relief_mask", alpha_mask_pixels(), non_color=False))
    links.new(tex.outputs["Color"], bsdf.inputs["Base Color"])
    clear = nodes.new("ShaderNodeBsdfTransparent")
    mix = nodes.new("ShaderNodeMixShader")
    links.new(tex.outputs["Alpha"], mix.inputs["Fac"])
    links.new(clear.outputs[0], mix.inputs[1])
    links.new(bsdf.outputs[0], mix.inputs[2])
    links.new(mix.outputs[0], nodes["Material Output"].inputs["Surface"])
    grid_object("ALeaf", 2.5, 1, (-1.3, 0.3, 1.2), mat)
    half, bsdf = _material("AHalf", "ShaderNodeBsdfPrincipled", (0.8, 0.3, 0.3), 0.7)
    bsdf.inputs["Alpha"].default_value = 0.5
    if bpy.app.version < (4, 2, 0):  # EEVEE's setting; Cycles ignores it in either version
        half.blend_method = "BLEND"
    grid_object("AHalf", 1.6, 1, (1.6, 0.2, 0.9), half)
    scenes.light("SUN", (-1.0, -1.5, 6.0), target=(0.0, 0.0, 0.0), energy=3.0)
    return {"regions": {}}


BUILDERS = {name[len("build_"):]: fn for name, fn in globals().items()
            if name.startswith("build_") and callable(fn)}
