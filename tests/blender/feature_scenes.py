"""Scenes for the feature tests (passes, textures, colour attributes, geometry types, previews).

They live apart from scenes.py on purpose: the Cycles cache key of the older tests hashes
scenes.py and render_scene.py, so adding builders there would re-render every shared
reference. Builders follow scenes.py's convention: ``build_<name>(resolution)`` builds into the
current scene and returns an ``info`` dict of facts the tests check.
"""

import math

import bpy

import scenes
from scenes import WHITE, RED, GREEN

IS_4X = bpy.app.version >= (4, 0, 0)


def _clear(resolution):
    scene = scenes.clear_scene(resolution)
    for coll in (bpy.data.images, bpy.data.curves, bpy.data.metaballs, bpy.data.node_groups,
                 bpy.data.collections):
        for block in list(coll):
            coll.remove(block)
    return scene


def emission(name, color, strength):
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    nodes = mat.node_tree.nodes
    nodes.clear()
    node = nodes.new("ShaderNodeEmission")
    node.inputs["Color"].default_value = (*color, 1.0)
    node.inputs["Strength"].default_value = strength
    output = nodes.new("ShaderNodeOutputMaterial")
    mat.node_tree.links.new(node.outputs["Emission"], output.inputs["Surface"])
    return mat


# ----------------------------------------------------------------------------- passes

def build_passes_room(resolution):
    """A small room: white floor, red back wall, a green box, an emissive panel, a point light.

    Direct, indirect (one bounce between the walls), emission and a shadow all appear in the
    picture, so every pass has something in it; the camera sees some background in the top
    left corner (no back wall there) for the passes' empty values.
    """
    _clear(resolution)
    white, red, green = (scenes.diffuse(n, c) for n, c in
                         (("White", WHITE), ("Red", RED), ("Green", GREEN)))
    scenes.quad("Floor", scenes._rect_z(0.0, -2.0, 2.0, -2.0, 2.0), white, (0, 0, 1))
    scenes.quad("Back", scenes._rect_y(2.0, -2.0, 1.0, 0.0, 3.0), red, (0, 0, 1))
    scenes.box("Box", (0.4, 0.3), (0.8, 0.6, 0.9), 25.0, green)
    glow = emission("Glow", (1.0, 0.6, 0.2), 2.0)
    scenes.quad("Panel", scenes._rect_x(-1.9, 0.5, 1.5, 0.5, 1.2), glow, (0, 0, 0.8))
    scenes.light("POINT", (-0.6, -0.5, 2.4), energy=400.0, radius=0.0)
    scenes.camera((1.5, -4.5, 2.5), (0.0, 0.5, 0.6), angle_deg=50.0)
    return {}


# ----------------------------------------------------------------------------- textures

# A 3 x 2 image (asymmetric: a flip, a transpose or a channel swap changes the pixels), values
# as stored in the 8-bit image; rows from the bottom, as Blender's image pixels are.
CHECKER = [
    [(0.9, 0.2, 0.1), (0.1, 0.8, 0.3), (0.2, 0.3, 0.9)],
    [(1.0, 1.0, 0.2), (0.5, 0.5, 0.5), (0.05, 0.6, 0.8)],
]
SUN_STRENGTH = 3.0


def checker_image(name, colorspace):
    h, w = len(CHECKER), len(CHECKER[0])
    image = bpy.data.images.new(name, w, h, alpha=False, float_buffer=False)
    image.colorspace_settings.name = colorspace
    image.pixels = [c for row in CHECKER for rgb in row for c in (*rgb, 1.0)]
    image.pack()  # a packed image is read the same way by every engine and saved with the file
    return image


def _colored_by(name, node_type, principled=False):
    """(material, node): a material whose Diffuse BSDF colour (or Principled base colour) is the
    Color output of a new node of node_type."""
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    nodes = mat.node_tree.nodes
    nodes.clear()
    source = nodes.new(node_type)
    if principled:
        bsdf = nodes.new("ShaderNodeBsdfPrincipled")
        color = bsdf.inputs["Base Color"]
    else:
        bsdf = nodes.new("ShaderNodeBsdfDiffuse")
        bsdf.inputs["Roughness"].default_value = 0.0
        color = bsdf.inputs["Color"]
    output = nodes.new("ShaderNodeOutputMaterial")
    mat.node_tree.links.new(source.outputs["Color"], color)
    mat.node_tree.links.new(bsdf.outputs["BSDF"], output.inputs["Surface"])
    return mat, source


def textured(name, image, extension, interpolation="Closest", principled=False):
    mat, tex = _colored_by(name, "ShaderNodeTexImage", principled)
    tex.image = image
    tex.extension = extension
    tex.interpolation = interpolation
    return mat


def uv_quad(name, corners, uvs, material):
    obj = scenes.mesh_object(name, corners, [(0, 1, 2, 3)], material)
    layer = obj.data.uv_layers.new(name="UVMap")
    for loop, uv in zip(obj.data.loops, uvs):
        layer.data[loop.index].uv = uv
    return obj


# Four planes seen from above in a row along x, each 1 m, UVs from -0.5 to 1.5 on each (so the
# texture repeats, clips or extends around the middle half): (name, extension, colour space).
TEXTURE_PLANES = [("Repeat", "REPEAT", "sRGB"), ("Clip", "CLIP", "sRGB"),
                  ("Extend", "EXTEND", "sRGB"), ("NonColor", "REPEAT", "Non-Color")]


def build_textured_planes(resolution):
    """Textured planes under a sun of strength 3 straight down, an ortho camera from above.

    Plane i spans x in [2i, 2i + 1.9], y in [0, 1.9] (z = 0); UV (u, v) = (-0.5, -0.5) at its
    (x0, y0) corner and (1.5, 1.5) at the opposite one. Closest interpolation: every pixel is
    albedo(texel) / pi * 3 exactly. A fifth plane at x in [8, 9.9] has per-corner colours
    (Color Attribute node): face colours of COLOR_FACES. Above them (y in [3, 4.9]): at
    x in [0, 1.9] a Principled BSDF whose Base Color is the checker (sRGB, REPEAT, Closest, UVs
    as above), at x in [2, 3.9] an Attribute node reading point colours POINT_COLORS.
    """
    _clear(resolution)
    images = {cs: checker_image(f"Checker {cs}", cs) for cs in ("sRGB", "Non-Color")}
    for i, (name, extension, cs) in enumerate(TEXTURE_PLANES):
        x0 = 2.0 * i
        corners = [(x0, 0.0, 0.0), (x0 + 1.9, 0.0, 0.0), (x0 + 1.9, 1.9, 0.0), (x0, 1.9, 0.0)]
        uv_quad(name, corners, [(-0.5, -0.5), (1.5, -0.5), (1.5, 1.5), (-0.5, 1.5)],
                textured(name, images[cs], extension))
    _color_attribute_plane()
    corners = [(0.0, 3.0, 0.0), (1.9, 3.0, 0.0), (1.9, 4.9, 0.0), (0.0, 4.9, 0.0)]
    uv_quad("Principled", corners, [(-0.5, -0.5), (1.5, -0.5), (1.5, 1.5), (-0.5, 1.5)],
            textured("Principled", images["sRGB"], "REPEAT", principled=True))
    _point_attribute_plane()
    scenes.light("SUN", (0.0, 0.0, 5.0), target=(0.0, 0.0, 0.0), energy=SUN_STRENGTH)
    cam = scenes.camera((4.95, 0.95, 5.0), (4.95, 0.95, 0.0), ortho_scale=10.4)
    cam.data.clip_start = 0.1
    return {"planes": [p[0] for p in TEXTURE_PLANES], "sun": SUN_STRENGTH}


# Two triangles of the colour-attribute plane, each with one colour at all its corners (linear).
COLOR_FACES = [(0.7, 0.2, 0.05), (0.1, 0.3, 0.9)]


def _color_attribute_plane():
    mat, attr = _colored_by("VertexColor", "ShaderNodeVertexColor")
    attr.layer_name = "Col"
    x0 = 8.0
    verts = [(x0, 0.0, 0.0), (x0 + 1.9, 0.0, 0.0), (x0 + 1.9, 1.9, 0.0), (x0, 1.9, 0.0)]
    obj = scenes.mesh_object("Colored", verts, [(0, 1, 2), (0, 2, 3)], mat)
    colors = obj.data.color_attributes.new("Col", 'FLOAT_COLOR', 'CORNER')
    for poly, rgb in zip(obj.data.polygons, COLOR_FACES):
        for loop in poly.loop_indices:
            colors.data[loop].color = (*rgb, 1.0)
    return obj


# Linear colours of the Attribute plane's corners (x0, y0), (x1, y0), (x1, y1), (x0, y1).
POINT_COLORS = [(0.9, 0.1, 0.1), (0.1, 0.9, 0.1), (0.1, 0.1, 0.9), (0.9, 0.9, 0.1)]


def _point_attribute_plane():
    mat, attr = _colored_by("Attribute", "ShaderNodeAttribute")
    attr.attribute_type = 'GEOMETRY'
    attr.attribute_name = "PointCol"
    verts = [(2.0, 3.0, 0.0), (3.9, 3.0, 0.0), (3.9, 4.9, 0.0), (2.0, 4.9, 0.0)]
    obj = scenes.mesh_object("Attribute", verts, [(0, 1, 2), (0, 2, 3)], mat)
    colors = obj.data.color_attributes.new("PointCol", 'FLOAT_COLOR', 'POINT')
    for i, rgb in enumerate(POINT_COLORS):
        colors.data[i].color = (*rgb, 1.0)
    return obj


def build_odd_textures(resolution):
    """Textures a real file can hold that RSM must survive: a missing image file, an Image
    Texture node without an image (both magenta, as Cycles), a float image with values above 1,
    a mesh without a UV map, Cubic interpolation; under the sun and camera of textured_planes,
    in a row along x from 0, each 1.9 m wide, y in [0, 1.9]."""
    info = build_textured_planes(resolution)
    for ob in [ob for ob in bpy.data.objects if ob.type == 'MESH']:
        bpy.data.objects.remove(ob, do_unlink=True)
    missing = bpy.data.images.new("Missing", 4, 4)
    missing.source = 'FILE'
    missing.filepath = "//does/not/exist.png"
    bright = bpy.data.images.new("Bright", 2, 2, float_buffer=True)
    bright.pixels = [2.0, 0.5, 0.1, 1.0] * 4
    no_image = textured("NoImage", missing, "CLIP")
    no_image.node_tree.nodes["Image Texture"].image = None
    materials = [textured("MissingFile", missing, "REPEAT"), no_image,
                 textured("Bright", bright, "EXTEND", "Cubic")]
    for i, mat in enumerate(materials):
        x0 = 2.0 * i
        corners = [(x0, 0.0, 0.0), (x0 + 1.9, 0.0, 0.0), (x0 + 1.9, 1.9, 0.0), (x0, 1.9, 0.0)]
        if i < 2:
            uv_quad(mat.name, corners, [(0, 0), (1, 0), (1, 1), (0, 1)], mat)
        else:  # no UV map
            scenes.mesh_object(mat.name, corners, [(0, 1, 2, 3)], mat)
    info["planes"] = [m.name for m in materials]
    return info


def build_textured_room(resolution):
    """A room whose back wall has the checker texture (Linear, REPEAT, 4 x 4 tiles) and whose
    floor is white, lit by a point light: the wall's colours bleed onto the floor."""
    _clear(resolution)
    white = scenes.diffuse("White", WHITE)
    image = checker_image("Checker", "sRGB")
    scenes.quad("Floor", scenes._rect_z(0.0, -2.0, 2.0, -2.0, 2.0), white, (0, 0, 1))
    uv_quad("Back", scenes._rect_y(2.0, -2.0, 2.0, 0.0, 3.0),
            [(0.0, 0.0), (4.0, 0.0), (4.0, 3.0), (0.0, 3.0)],
            textured("Wall", image, "REPEAT", "Linear"))
    scenes.box("Box", (0.5, 0.2), (0.8, 0.6, 0.9), 25.0, white)
    scenes.light("POINT", (-0.5, -0.5, 2.4), energy=500.0, radius=0.0)
    scenes.camera((1.0, -4.5, 2.2), (0.0, 0.5, 0.8), angle_deg=55.0)
    return {}


# ----------------------------------------------------------------------------- geometry

def _geometry_stage(resolution):
    """A white floor at z = 0, a sun, an ortho camera from above covering x, y in [-5, 5]."""
    _clear(resolution)
    white = scenes.diffuse("White", WHITE)
    scenes.quad("Floor", scenes._rect_z(0.0, -6.0, 6.0, -6.0, 6.0), white, (0, 0, 1))
    scenes.light("SUN", (0.0, 0.0, 10.0), target=(0.3, 0.2, 0.0), energy=3.0)
    scenes.camera((0.0, 0.0, 10.0), (0.0, 0.0, 0.0), ortho_scale=10.0)
    return scenes.diffuse("Red", RED)


def _link(obj):
    bpy.context.scene.collection.objects.link(obj)
    return obj


def _geometry_nodes_object(red):
    """A mesh object whose geometry nodes replace it with a 1 m cube (Mesh Cube node)."""
    tree = bpy.data.node_groups.new("MakeCube", "GeometryNodeTree")
    if IS_4X:
        tree.interface.new_socket("Geometry", in_out='OUTPUT', socket_type='NodeSocketGeometry')
    else:
        tree.outputs.new("NodeSocketGeometry", "Geometry")
    cube = tree.nodes.new("GeometryNodeMeshCube")
    material = tree.nodes.new("GeometryNodeSetMaterial")
    material.inputs["Material"].default_value = red
    out = tree.nodes.new("NodeGroupOutput")
    tree.links.new(cube.outputs["Mesh"], material.inputs["Geometry"])
    tree.links.new(material.outputs["Geometry"], out.inputs[0])
    ob = scenes.mesh_object("GeoNodes", [(0, 0, 0), (0.1, 0, 0), (0, 0.1, 0)], [(0, 1, 2)], None)
    modifier = ob.modifiers.new("GN", 'NODES')
    modifier.node_group = tree
    return ob


# Where each object is, as (x, y) of its centre in the 10 m square the camera sees; each lies
# within 0.6 m of its centre, and more than 1.8 m from the others.
GEOMETRY_OBJECTS = {"Curve": (-3.0, 3.0), "Text": (0.0, 3.0), "Metaball": (3.0, 3.0),
                    "GeoNodes": (-3.0, 0.0), "Instance A": (0.0, 0.0), "Instance B": (3.0, 0.0),
                    "Hidden": (-3.0, -3.0), "Holdout": (0.0, -3.0), "Unseen": (3.0, -3.0),
                    "Holdout collection": (4.5, 1.5)}


def build_geometry_types(resolution):
    """One object of each kind that is not a plain mesh, each red on the white floor.

    Curve: a bevelled Bezier circle; Text: the letter 'H'; Metaball: a ball; GeoNodes: a
    cube made by geometry nodes; Instance A/B: two instances of a collection holding one cube,
    at their own matrices (B rotated and scaled 0.5); Hidden: hide_render; Holdout: is_holdout
    (alpha 0 there, as Cycles); Unseen: visible_camera off (the floor shows, its shadow stays);
    Holdout collection: a 0.6 m box in a collection the view layer marks Holdout.
    """
    red = _geometry_stage(resolution)
    at = GEOMETRY_OBJECTS
    curve = bpy.data.curves.new("Curve", 'CURVE')
    curve.dimensions = '3D'
    spline = curve.splines.new('POLY')
    spline.points.add(3)
    for p, (x, y) in zip(spline.points, [(-0.4, -0.4), (0.4, -0.4), (0.4, 0.4), (-0.4, 0.4)]):
        p.co = (x, y, 0.5, 1.0)
    spline.use_cyclic_u = True
    curve.bevel_depth = 0.15
    curve.materials.append(red)
    _link(bpy.data.objects.new("Curve", curve)).location = (*at["Curve"], 0.0)

    text = bpy.data.curves.new("Text", 'FONT')
    text.body = "H"
    text.size = 1.6
    text.align_x = 'CENTER'
    text.align_y = 'CENTER'
    text.extrude = 0.05
    text.materials.append(red)
    _link(bpy.data.objects.new("Text", text)).location = (*at["Text"], 0.3)

    meta = bpy.data.metaballs.new("Metaball")
    element = meta.elements.new()
    element.radius = 0.7
    meta.materials.append(red)
    _link(bpy.data.objects.new("Metaball", meta)).location = (*at["Metaball"], 0.5)

    _geometry_nodes_object(red).location = (*at["GeoNodes"], 0.5)

    source = bpy.data.collections.new("Source")  # not linked to the scene: only instanced
    cube = scenes.box("SourceCube", (0.0, 0.0), (0.8, 0.8, 0.8), 0.0, red)
    bpy.context.scene.collection.objects.unlink(cube)
    source.objects.link(cube)
    for name, angle, scale in (("Instance A", 0.0, 1.0), ("Instance B", 30.0, 0.5)):
        empty = _link(bpy.data.objects.new(name, None))
        empty.instance_type = 'COLLECTION'
        empty.instance_collection = source
        empty.location = (*at[name], 0.0)
        empty.rotation_euler = (0.0, 0.0, math.radians(angle))
        empty.scale = (scale, scale, scale)

    for name in ("Hidden", "Holdout", "Unseen"):
        ob = scenes.box(name, at[name], (0.8, 0.8, 0.8), 0.0, red)
        if name == "Hidden":
            ob.hide_render = True
        elif name == "Holdout":
            ob.is_holdout = True
        else:
            ob.visible_camera = False
    collection = bpy.data.collections.new("Holdout collection")
    bpy.context.scene.collection.children.link(collection)
    ob = scenes.box("Holdout collection", at["Holdout collection"], (0.6, 0.6, 0.6), 0.0, red)
    bpy.context.scene.collection.objects.unlink(ob)
    collection.objects.link(ob)
    bpy.context.view_layer.layer_collection.children[collection.name].holdout = True
    return {"objects": at, "ortho_scale": 10.0}


BUILDERS = {name[len("build_"):]: fn for name, fn in globals().items()
            if name.startswith("build_") and callable(fn)}
