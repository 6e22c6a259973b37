"""Test scenes of material node programs (built with bpy alone, Blender 3.4 and 4.5, factory
startup): image textures through Mix, Hue/Saturation, ColorRamp, Mapping and the other nodes
the add-on compiles into material programs (addon/rsm_render/shader_program.py).

A file of its own, as material_scenes.py is, so that its Cycles references are keyed apart.
Each ``build_<name>(resolution)`` returns an ``info`` dict as scenes.py's builders do.

The node chains differ between versions where Blender's nodes do: 3.x's scenes use the
MixRGB and Separate/Combine RGB nodes, 4.x's the Mix node (data type RGBA, FLOAT or VECTOR)
and Separate/Combine Color; both make the same colours.
"""

import math

import bpy
import numpy as np

import scenes

# The tiles' grid: COLUMNS x ROWS square tiles of TILE metres, GAP apart, on a wall facing -y,
# seen by an orthographic camera WIDTH metres wide; tile (col, row) counts from the top left.
COLUMNS, ROWS = 4, 3
TILE, GAP = 1.0, 0.15
WIDTH = COLUMNS * TILE + (COLUMNS + 1) * GAP
SUN_FROM = (-2.0, -6.0, 4.0)
LEGACY = bpy.app.version < (4, 0, 0)  # 3.x files: MixRGB, Separate/Combine RGB


def tile_centre(col, row):
    x = (col - (COLUMNS - 1) / 2) * (TILE + GAP)
    z = ((ROWS - 1) / 2 - row) * (TILE + GAP)
    return x, z


def _image(name, pixels, non_color=False):
    """A packed 8-bit image of (H, W, 4) pixels in [0, 1] (row 0 at the bottom)."""
    h, w = pixels.shape[:2]
    img = bpy.data.images.new(name, w, h, alpha=True)
    if non_color:  # before the pixels: a generated image's colour space change regenerates it
        img.colorspace_settings.name = "Non-Color"
    img.pixels.foreach_set(np.ascontiguousarray(pixels, dtype=np.float32).reshape(-1))
    img.pack()
    return img


def _textures():
    """Smooth 16 x 16 patterns (a texel is two pixels or more on screen, so that both renderers
    see the same filtered colours): a colourful one, a grey one, a tangent-space normal map and
    an alpha mask of round holes."""
    rng = np.random.default_rng(13)
    colour = np.ones((16, 16, 4))
    colour[..., :3] = rng.uniform(0.1, 0.95, (16, 16, 3))
    yy, xx = np.mgrid[0:16, 0:16] + 0.5
    grey = np.ones((16, 16, 4))
    wave = np.sin(xx / 16 * 2 * np.pi) * np.cos(yy / 16 * 4 * np.pi)
    grey[..., :3] = (0.5 + 0.45 * wave)[..., None]
    normal = np.ones((16, 16, 4))
    slope_x, slope_y = 0.4 * np.cos(xx / 16 * 4 * np.pi), 0.4 * np.cos(yy / 16 * 2 * np.pi)
    n = np.stack([-slope_x, -slope_y, np.ones_like(xx)], -1)
    normal[..., :3] = n / np.linalg.norm(n, axis=-1, keepdims=True) * 0.5 + 0.5
    holes = np.ones((16, 16, 4))
    holes[..., :3] = (0.8, 0.7, 0.3)
    holes[..., 3] = (np.hypot((xx % 8) - 4, (yy % 8) - 4) > 2.5).astype(float)
    return (_image("Colour", colour), _image("Grey", grey), _image("Normal", normal, True),
            _image("Holes", holes))


class _Graph:
    """A material of one Principled BSDF whose Base Color the caller wires up."""

    def __init__(self, name):
        self.mat = bpy.data.materials.new(name)
        self.mat.use_nodes = True
        self.nodes, self.links = self.mat.node_tree.nodes, self.mat.node_tree.links
        self.nodes.clear()
        self.bsdf = self.nodes.new("ShaderNodeBsdfPrincipled")
        self.bsdf.inputs["Roughness"].default_value = 1.0
        if bpy.app.version >= (4, 0, 0):
            self.bsdf.inputs["Specular IOR Level"].default_value = 0.0
        else:
            self.bsdf.inputs["Specular"].default_value = 0.0
        out = self.nodes.new("ShaderNodeOutputMaterial")
        self.links.new(self.bsdf.outputs["BSDF"], out.inputs["Surface"])

    def node(self, kind, **settings):
        n = self.nodes.new(kind)
        for key, value in settings.items():
            setattr(n, key, value)
        return n

    def link(self, a, b):
        self.links.new(a, b)

    def image(self, img, vector=None):
        tex = self.node("ShaderNodeTexImage", image=img)
        if vector is not None:
            self.link(vector, tex.inputs["Vector"])
        return tex

    def mapping(self, scale=(1, 1, 1), rotation=(0, 0, 0), location=(0, 0, 0), coord="UV",
                vector_type="POINT"):
        tc = self.node("ShaderNodeTexCoord")
        m = self.node("ShaderNodeMapping", vector_type=vector_type)
        m.inputs["Scale"].default_value = scale
        m.inputs["Rotation"].default_value = rotation
        m.inputs["Location"].default_value = location
        self.link(tc.outputs[coord], m.inputs["Vector"])
        return m.outputs["Vector"]

    def mix(self, blend, fac, a, b, clamp=False):
        """A colour mix of a and b (sockets or RGBA tuples): MixRGB in 3.x, Mix in 4.x."""
        if LEGACY:
            n = self.node("ShaderNodeMixRGB", blend_type=blend, use_clamp=clamp)
            ins = (n.inputs["Fac"], n.inputs["Color1"], n.inputs["Color2"])
            out = n.outputs["Color"]
        else:
            n = self.node("ShaderNodeMix", data_type="RGBA", blend_type=blend, clamp_result=clamp)
            ins = [next(s for s in n.inputs if s.identifier == i)
                   for i in ("Factor_Float", "A_Color", "B_Color")]
            out = next(s for s in n.outputs if s.identifier == "Result_Color")
        for socket, value in zip(ins, (fac, a, b)):
            if isinstance(value, bpy.types.NodeSocket):
                self.link(value, socket)
            else:
                socket.default_value = value
        return out

    def base(self, socket):
        self.link(socket, self.bsdf.inputs["Base Color"])


def _materials(colour, grey):
    """Twelve materials, one per tile, each a different chain of nodes over the images."""
    mats = []
    # 0: tiled (Mapping's scale) colour texture.
    g = _Graph("Tiled")
    g.base(g.image(colour, g.mapping(scale=(2, 2, 1))).outputs["Color"])
    mats.append(g)
    # 1: Hue/Saturation/Value on the colour texture.
    g = _Graph("HueSat")
    hsv = g.node("ShaderNodeHueSaturation")
    hsv.inputs["Hue"].default_value = 0.3
    hsv.inputs["Saturation"].default_value = 1.3
    hsv.inputs["Value"].default_value = 0.9
    g.link(g.image(colour).outputs["Color"], hsv.inputs["Color"])
    g.base(hsv.outputs["Color"])
    mats.append(g)
    # 2: a three-stop ColorRamp on the grey texture.
    g = _Graph("Ramp")
    ramp = g.node("ShaderNodeValToRGB")
    els = ramp.color_ramp.elements
    els[0].color, els[1].color = (0.05, 0.1, 0.6, 1), (0.9, 0.8, 0.2, 1)
    mid = els.new(0.5)
    mid.color = (0.8, 0.2, 0.1, 1)
    g.link(g.image(grey).outputs["Color"], ramp.inputs["Fac"])
    g.base(ramp.outputs["Color"])
    mats.append(g)
    # 3: the two textures multiplied (the grey one rotated and tiled).
    g = _Graph("Multiply")
    b = g.image(grey, g.mapping(scale=(3, 3, 1), rotation=(0, 0, math.radians(30))))
    g.base(g.mix("MULTIPLY", 0.8, g.image(colour).outputs["Color"], b.outputs["Color"]))
    mats.append(g)
    # 4: overlay of the colour texture with a constant, clamped.
    g = _Graph("Overlay")
    g.base(g.mix("OVERLAY", 0.7, g.image(colour).outputs["Color"], (0.9, 0.4, 0.2, 1), clamp=True))
    mats.append(g)
    # 5: Invert of the grey texture screened over the colour one.
    g = _Graph("InvertScreen")
    inv = g.node("ShaderNodeInvert")
    inv.inputs["Fac"].default_value = 0.8
    g.link(g.image(grey).outputs["Color"], inv.inputs["Color"])
    g.base(g.mix("SCREEN", 0.5, g.image(colour).outputs["Color"], inv.outputs["Color"]))
    mats.append(g)
    # 6: Gamma, then Bright/Contrast.
    g = _Graph("GammaBright")
    gamma = g.node("ShaderNodeGamma")
    gamma.inputs["Gamma"].default_value = 1.8
    bc = g.node("ShaderNodeBrightContrast")
    bc.inputs["Bright"].default_value = 0.1
    bc.inputs["Contrast"].default_value = 0.3
    g.link(g.image(colour).outputs["Color"], gamma.inputs["Color"])
    g.link(gamma.outputs["Color"], bc.inputs["Color"])
    g.base(bc.outputs["Color"])
    mats.append(g)
    # 7: Math on the grey texture into a constant-interpolation ramp.
    g = _Graph("MathRamp")
    math_node = g.node("ShaderNodeMath", operation="MULTIPLY_ADD")
    math_node.inputs[1].default_value = 0.8
    math_node.inputs[2].default_value = 0.1
    g.link(g.image(grey).outputs["Color"], math_node.inputs[0])
    ramp = g.node("ShaderNodeValToRGB")
    ramp.color_ramp.interpolation = "CONSTANT"
    els = ramp.color_ramp.elements
    els[0].color, els[1].color = (0.7, 0.7, 0.1, 1), (0.1, 0.5, 0.7, 1)
    els[1].position = 0.55
    g.link(math_node.outputs[0], ramp.inputs["Fac"])
    g.base(ramp.outputs["Color"])
    mats.append(g)
    # 8: a checker (on the UVs) lighter-mixed with the tiled colour texture.
    g = _Graph("Checker")
    chk = g.node("ShaderNodeTexChecker")
    chk.inputs["Scale"].default_value = 4.0
    chk.inputs["Color1"].default_value = (0.8, 0.8, 0.8, 1)
    chk.inputs["Color2"].default_value = (0.2, 0.3, 0.2, 1)
    g.link(g.mapping(), chk.inputs["Vector"])
    g.base(g.mix("LIGHTEN", 0.6, chk.outputs["Color"],
                 g.image(colour, g.mapping(scale=(1.5, 1.5, 1))).outputs["Color"]))
    mats.append(g)
    # 9: the colour texture's channels swapped (separate, combine) and saturated by HSV.
    g = _Graph("Swizzle")
    tex = g.image(colour)
    if LEGACY:
        sep, comb = g.node("ShaderNodeSeparateRGB"), g.node("ShaderNodeCombineRGB")
    else:
        sep, comb = g.node("ShaderNodeSeparateColor"), g.node("ShaderNodeCombineColor")
    g.link(tex.outputs["Color"], sep.inputs[0])
    for i, j in ((0, 2), (1, 0), (2, 1)):
        g.link(sep.outputs[i], comb.inputs[j])
    hsv = g.node("ShaderNodeHueSaturation")
    hsv.inputs["Saturation"].default_value = 0.6
    g.link(comb.outputs[0], hsv.inputs["Color"])
    g.base(hsv.outputs["Color"])
    mats.append(g)
    # 10: the colour texture on Generated coordinates, darkened by a gradient.
    g = _Graph("Generated")
    tex = g.image(colour, g.mapping(scale=(1.0, 1.0, 1.0), coord="Generated"))
    grad = g.node("ShaderNodeTexGradient", gradient_type="LINEAR")
    g.link(g.mapping(coord="Generated"), grad.inputs["Vector"])
    g.base(g.mix("DARKEN", 0.9, tex.outputs["Color"], grad.outputs["Color"]))
    mats.append(g)
    # 11: soft light of the grey texture over the colour one, at the Object coordinates.
    g = _Graph("SoftLight")
    tex = g.image(colour, g.mapping(scale=(0.8, 0.8, 0.8), location=(0.5, 0.5, 0), coord="Object"))
    g.base(g.mix("SOFT_LIGHT", 1.0, tex.outputs["Color"], g.image(grey).outputs["Color"]))
    mats.append(g)
    return mats


def _tile(name, col, row, material):
    """A TILE-metre square facing -y at its grid place, with UVs [0, 1]^2 (u along x, v up)."""
    x, z = tile_centre(col, row)
    bpy.ops.mesh.primitive_plane_add(size=TILE, location=(x, 0.0, z), rotation=(math.pi / 2, 0, 0))
    obj = bpy.context.active_object
    obj.name = name
    obj.data.materials.append(material)
    return obj


def _normal_map(g, img):
    """Image Texture (Non-Color) -> Normal Map -> the BSDF's Normal."""
    tex = g.image(img)
    nm = g.node("ShaderNodeNormalMap")
    nm.inputs["Strength"].default_value = 1.0
    g.link(tex.outputs["Color"], nm.inputs["Color"])
    g.link(nm.outputs["Normal"], g.bsdf.inputs["Normal"])


def _build(resolution, relief):
    scenes.clear_scene(resolution)
    for img in list(bpy.data.images):
        bpy.data.images.remove(img)
    colour, grey, normal, holes = _textures()
    graphs = _materials(colour, grey)
    for i, g in enumerate(graphs):
        if relief and i % 2 == 0:
            _normal_map(g, normal)
        _tile(f"Tile{i}", i % COLUMNS, i // COLUMNS, g.mat)
    if relief:
        # A leaf card: the holes' image as Principled Alpha, in front of the middle tiles, in
        # the sun, casting a patterned shadow on them.
        g = _Graph("Mask")
        tex = g.image(holes)
        g.base(tex.outputs["Color"])
        g.link(tex.outputs["Alpha"], g.bsdf.inputs["Alpha"])
        bpy.ops.mesh.primitive_plane_add(size=1.2, location=(0.2, -0.8, 0.3),
                                         rotation=(math.pi / 2, 0, 0))
        bpy.context.active_object.data.materials.append(g.mat)
    scenes.camera((0.0, -10.0, 0.0), (0.0, 0.0, 0.0), ortho_scale=WIDTH)
    scenes.light("SUN", SUN_FROM, target=(0.0, 0.0, 0.0), energy=3.0, radius=0.0)
    return {"regions": {}, "cells": [COLUMNS, ROWS]}


def build_node_materials(resolution):
    """Twelve tiles of node-chain materials over two images, in a sun, direct light."""
    return _build(resolution, relief=False)


def build_node_materials_relief(resolution):
    """The same tiles, every other one with a tangent-space normal map, and an alpha-masked
    card in front casting a patterned shadow (the relief work of issue 13 renders these)."""
    return _build(resolution, relief=True)


BUILDERS = {name[len("build_"):]: fn for name, fn in globals().items()
            if name.startswith("build_") and callable(fn)}
