"""Test scenes built from nothing with bpy alone (Blender 3.4 and 4.5, factory startup).

Each ``build_<name>(resolution)`` clears the current scene, builds one scene into it and
returns an ``info`` dict: ``regions`` maps a name to the four world-space corners (metres) of a
planar patch of a surface; ``render_scene.py`` turns each into a mask of the pixels that see
that patch unoccluded. Other keys are facts a test checks against (light power, heights).

Everything is Diffuse BSDF (no Principled: its diffuse lobe differs between engines), the
world is black, and the geometry is asymmetric so that a flipped or mirrored image, or
swapped channels, would fail a comparison. Walls are single-sided quads whose normals face
into the room; boxes are closed with outward normals.
"""

import math

import bpy
from mathutils import Vector

WHITE = (0.8, 0.8, 0.8)
RED = (0.8, 0.1, 0.1)
GREEN = (0.1, 0.8, 0.1)


# ----------------------------------------------------------------------------- helpers

def clear_scene(resolution):
    """Remove every object and orphan data-block; set a square resolution at 100 %."""
    scene = bpy.context.scene
    for obj in list(bpy.data.objects):
        bpy.data.objects.remove(obj, do_unlink=True)
    for coll in (bpy.data.meshes, bpy.data.lights, bpy.data.cameras, bpy.data.materials):
        for block in list(coll):
            coll.remove(block)
    scene.render.resolution_x = resolution
    scene.render.resolution_y = resolution
    scene.render.resolution_percentage = 100
    scene.render.pixel_aspect_x = 1.0
    scene.render.pixel_aspect_y = 1.0
    _black_world(scene)
    return scene


def _black_world(scene):
    world = scene.world or bpy.data.worlds.new("World")
    scene.world = world
    world.color = (0.0, 0.0, 0.0)
    world.use_nodes = True
    nodes = world.node_tree.nodes
    nodes.clear()
    background = nodes.new("ShaderNodeBackground")
    background.inputs["Color"].default_value = (0.0, 0.0, 0.0, 1.0)
    background.inputs["Strength"].default_value = 0.0
    output = nodes.new("ShaderNodeOutputWorld")
    world.node_tree.links.new(background.outputs["Background"], output.inputs["Surface"])


def diffuse(name, color):
    """A material that is a single Diffuse BSDF (roughness 0, i.e. Lambert)."""
    mat = bpy.data.materials.new(name)
    mat.use_nodes = True
    mat.diffuse_color = (*color, 1.0)
    nodes = mat.node_tree.nodes
    nodes.clear()
    bsdf = nodes.new("ShaderNodeBsdfDiffuse")
    bsdf.inputs["Color"].default_value = (*color, 1.0)
    bsdf.inputs["Roughness"].default_value = 0.0
    output = nodes.new("ShaderNodeOutputMaterial")
    mat.node_tree.links.new(bsdf.outputs["BSDF"], output.inputs["Surface"])
    return mat


def mesh_object(name, vertices, faces, material):
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata([tuple(v) for v in vertices], [], [tuple(f) for f in faces])
    mesh.update()
    if material is not None:
        mesh.materials.append(material)
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def _facing(corners, toward):
    """The corners in an order whose right-hand normal points at ``toward``."""
    c = [Vector(p) for p in corners]
    normal = (c[1] - c[0]).cross(c[2] - c[1])
    centre = sum(c, Vector()) / len(c)
    return corners if normal.dot(Vector(toward) - centre) > 0 else corners[::-1]


def quad(name, corners, material, toward):
    """One planar quad (two triangles in the mesh) whose normal faces the point ``toward``."""
    return mesh_object(name, _facing(corners, toward), [(0, 1, 2, 3)], material)


def box(name, centre_xy, size, angle_deg, material, z0=0.0):
    """A closed box of ``size`` (x, y, z) m standing at height z0, turned about Z."""
    sx, sy, sz = size[0] / 2, size[1] / 2, size[2]
    a = math.radians(angle_deg)
    ca, sa = math.cos(a), math.sin(a)
    cx, cy = centre_xy
    verts = []
    for z in (z0, z0 + sz):
        for x, y in ((-sx, -sy), (sx, -sy), (sx, sy), (-sx, sy)):
            verts.append((cx + ca * x - sa * y, cy + sa * x + ca * y, z))
    faces = [(0, 3, 2, 1), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)]
    return mesh_object(name, verts, faces, material)


def look_at(obj, target):
    """Turn an object (camera or light) so that its local -Z points at ``target``."""
    direction = Vector(target) - obj.location
    obj.rotation_mode = "QUATERNION"
    obj.rotation_quaternion = direction.to_track_quat("-Z", "Y")


def camera(location, target, angle_deg=None, ortho_scale=None):
    cam = bpy.data.cameras.new("Camera")
    cam.sensor_fit = "AUTO"
    cam.sensor_width = 36.0
    cam.clip_start = 0.01
    cam.clip_end = 100.0
    if ortho_scale is not None:
        cam.type = "ORTHO"
        cam.ortho_scale = ortho_scale
    else:
        cam.type = "PERSP"
        cam.lens_unit = "FOV"
        cam.angle = math.radians(angle_deg)
    obj = bpy.data.objects.new("Camera", cam)
    bpy.context.scene.collection.objects.link(obj)
    obj.location = location
    look_at(obj, target)
    bpy.context.scene.camera = obj
    return obj


def light(kind, location, target=None, energy=100.0, radius=0.0, color=(1.0, 1.0, 1.0),
          **props):
    data = bpy.data.lights.new(kind.title(), type=kind)
    data.energy = energy
    data.color = color
    data.use_shadow = True
    if kind == "SUN":
        data.angle = radius
    else:
        data.shadow_soft_size = radius
    for key, value in props.items():
        setattr(data, key, value)
    obj = bpy.data.objects.new(kind.title(), data)
    bpy.context.scene.collection.objects.link(obj)
    obj.location = location
    if target is not None:
        look_at(obj, target)
    return obj


def room(x0, x1, y0, y1, z0, z1, materials, skip=()):
    """Six inward-facing walls; ``materials`` maps floor/ceiling/left/right/back/front."""
    centre = ((x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2)
    walls = {
        "floor": [(x0, y0, z0), (x1, y0, z0), (x1, y1, z0), (x0, y1, z0)],
        "ceiling": [(x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1)],
        "left": [(x0, y0, z0), (x0, y1, z0), (x0, y1, z1), (x0, y0, z1)],
        "right": [(x1, y0, z0), (x1, y1, z0), (x1, y1, z1), (x1, y0, z1)],
        "back": [(x0, y1, z0), (x1, y1, z0), (x1, y1, z1), (x0, y1, z1)],
        "front": [(x0, y0, z0), (x1, y0, z0), (x1, y0, z1), (x0, y0, z1)],
    }
    return {name: quad(name, corners, materials[name], centre)
            for name, corners in walls.items() if name not in skip}


def _rect_x(x, y0, y1, z0, z1):
    return [(x, y0, z0), (x, y1, z0), (x, y1, z1), (x, y0, z1)]


def _rect_y(y, x0, x1, z0, z1):
    return [(x0, y, z0), (x1, y, z0), (x1, y, z1), (x0, y, z1)]


def _rect_z(z, x0, x1, y0, y1):
    return [(x0, y0, z), (x1, y0, z), (x1, y1, z), (x0, y1, z)]


# ----------------------------------------------------------------------------- scenes

PLANE_POINT = dict(power=1000.0, height=2.0, albedo=0.8)


def build_plane_point(resolution):
    """A 20 m white plane, a point light 2 m above the origin, an ortho camera looking down.

    The foot of the light (the origin) is the centre of the image; the analytic radiance
    there is rho/pi * P/(4 pi h^2). The plane is offset so that nothing is centred on it.
    """
    clear_scene(resolution)
    p = PLANE_POINT
    white = diffuse("White", (p["albedo"],) * 3)
    quad("Plane", _rect_z(0.0, -9.0, 11.0, -8.0, 12.0), white, (0, 0, 1))
    light("POINT", (0.0, 0.0, p["height"]), energy=p["power"], radius=0.0)
    # Up vector of the camera is +Y (to_track_quat), so +X is right and +Y up in the image.
    camera((0.0, 0.0, 5.0), (0.0, 0.0, 0.0), ortho_scale=4.0)
    half = 2.0 * 4.0 / resolution  # 4x4 pixel centres; the mask keeps the inner 2x2
    expected = p["albedo"] / math.pi * p["power"] / (4 * math.pi * p["height"] ** 2)
    return {"regions": {"foot": _rect_z(0.0, -half, half, -half, half)},
            "expected_foot": expected, **p}


CORNELL_CAMERA = dict(location=(0.06, -0.975, 1.04), target=(-0.02, 1.0, 0.9), angle_deg=92.0)


def _cornell(resolution):
    """The Cornell room: x in [-1, 1] (red at -x, green at +x), y in [-1, 1], z in [0, 2].

    Closed on all six sides; the camera is inside, close to the front wall (y = -1).
    """
    clear_scene(resolution)
    white = diffuse("White", WHITE)
    red = diffuse("Red", RED)
    green = diffuse("Green", GREEN)
    room(-1.0, 1.0, -1.0, 1.0, 0.0, 2.0,
         dict(floor=white, ceiling=white, back=white, front=white, left=red, right=green))
    box("TallBox", (-0.38, 0.45), (0.48, 0.48, 1.2), 18.0, white)
    box("ShortBox", (0.36, -0.05), (0.5, 0.5, 0.55), -17.0, white)
    camera(**CORNELL_CAMERA)
    e = 0.03  # keep region patches off the seams
    regions = {
        # white surfaces along the coloured walls, for colour bleeding
        "floor_by_red": _rect_z(0.0, -1 + e, -0.78, -0.2, 1 - e),
        "floor_by_green": _rect_z(0.0, 0.78, 1 - e, -0.2, 1 - e),
        "back_by_red": _rect_y(1.0, -1 + e, -0.78, e, 2 - e),
        "back_by_green": _rect_y(1.0, 0.78, 1 - e, e, 2 - e),
        "back_mid": _rect_y(1.0, -0.3, 0.3, 1.3, 1.9),
        "floor_mid": _rect_z(0.0, -0.2, 0.2, -0.2, 0.2),
        "ceiling": _rect_z(2.0, -1 + e, 1 - e, -0.3, 1 - e),
        "red_wall": _rect_x(-1.0, -0.2, 1 - e, e, 2 - e),
        "green_wall": _rect_x(1.0, -0.2, 1 - e, e, 2 - e),
    }
    return {"regions": regions}


def build_cornell_spot(resolution):
    info = _cornell(resolution)
    light("SPOT", (0.12, 0.18, 1.9), target=(0.12, 0.18, 0.0), energy=300.0, radius=0.0,
          spot_size=math.radians(100.0), spot_blend=0.2)
    return info


def build_cornell_point(resolution):
    info = _cornell(resolution)
    light("POINT", (0.12, 0.18, 1.55), energy=200.0, radius=0.0)
    return info


def build_cornell_area(resolution):
    info = _cornell(resolution)
    lamp = light("AREA", (0.1, 0.15, 1.96), target=(0.1, 0.15, 0.0), energy=200.0,
                 shape="SQUARE", size=0.5)
    lamp.rotation_mode = "XYZ"
    lamp.rotation_euler = (0.0, 0.0, math.radians(12.0))  # facing down, turned a little
    lamp.visible_camera = False  # the RSM engine does not draw lights; neither may Cycles
    return info


SUN_ROOM = dict(window_y=(-0.9, 0.85), window_z=(0.55, 2.1))


def build_sun_room(resolution):
    """A 3.2 x 2.6 x 2.4 m closed room lit by a sun through a window in the +x wall."""
    clear_scene(resolution)
    x0, x1, y0, y1, z0, z1 = -1.6, 1.6, -1.3, 1.3, 0.0, 2.4
    floor = diffuse("Floor", (0.75, 0.55, 0.35))
    white = diffuse("White", WHITE)
    blue = diffuse("Blue", (0.3, 0.45, 0.8))
    room(x0, x1, y0, y1, z0, z1,
         dict(floor=floor, ceiling=white, left=white, back=blue, front=white, right=None),
         skip=("right",))
    wy0, wy1 = SUN_ROOM["window_y"]
    wz0, wz1 = SUN_ROOM["window_z"]
    inside = (0.0, 0.0, 1.0)
    for name, corners in (("WallBelow", _rect_x(x1, y0, y1, z0, wz0)),
                          ("WallAbove", _rect_x(x1, y0, y1, wz1, z1)),
                          ("WallSide0", _rect_x(x1, y0, wy0, wz0, wz1)),
                          ("WallSide1", _rect_x(x1, wy1, y1, wz0, wz1))):
        quad(name, corners, white, inside)
    # A low block under the window so that the sunlit patch has a shadowed step in it.
    box("Block", (-0.2, 0.25), (0.55, 0.4, 0.4), 25.0, white)
    # Sun from +x, 30 degrees above the horizon, swung 15 degrees towards -y.
    elevation, azimuth = math.radians(30.0), math.radians(-15.0)
    to_sun = Vector((math.cos(elevation) * math.cos(azimuth),
                     math.cos(elevation) * math.sin(azimuth), math.sin(elevation)))
    sun = light("SUN", (3.0, 0.0, 3.0), energy=5.0, radius=0.0)
    look_at(sun, Vector(sun.location) - to_sun)
    camera((1.38, -1.12, 1.65), (-0.9, 0.5, 0.5), angle_deg=84.0)
    return {"regions": {
        "floor": _rect_z(0.0, x0 + 0.05, x1 - 0.05, y0 + 0.05, y1 - 0.05),
        "back": _rect_y(y1, x0 + 0.05, x1 - 0.05, 0.05, z1 - 0.05),
        "ceiling": _rect_z(z1, x0 + 0.05, x1 - 0.05, y0 + 0.05, y1 - 0.05),
        "left": _rect_x(x0, y0 + 0.05, y1 - 0.05, 0.05, z1 - 0.05),
    }, "to_sun": tuple(to_sun), **SUN_ROOM}


def build_box_on_floor(resolution):
    """A box standing exactly on a lit floor (its bottom face coincides with the floor)."""
    clear_scene(resolution)
    floor = diffuse("Floor", (0.7, 0.7, 0.65))
    orange = diffuse("Orange", (0.8, 0.4, 0.1))
    quad("Floor", _rect_z(0.0, -4.0, 5.0, -3.5, 4.5), floor, (0, 0, 1))
    box("Box", (0.2, 0.1), (1.0, 0.7, 0.5), 23.0, orange)
    box("Slab", (-0.9, 0.6), (0.4, 0.9, 0.08), -8.0, orange)  # thin: contact over a large area
    light("SPOT", (1.6, -1.2, 2.6), target=(0.1, 0.2, 0.0), energy=800.0, radius=0.0,
          spot_size=math.radians(70.0), spot_blend=0.25)
    camera((-2.2, -3.0, 2.1), (0.15, 0.2, 0.2), angle_deg=50.0)
    return {"regions": {"floor": _rect_z(0.0, -4.0, 5.0, -3.5, 4.5)}}


# ----------------------------------------------------------------------------- bad scenes

def build_no_camera(resolution):
    """The Cornell spot scene with its camera deleted: a render must fail, naming the camera."""
    info = build_cornell_spot(resolution)
    cam = bpy.context.scene.camera
    bpy.context.scene.camera = None
    bpy.data.objects.remove(cam, do_unlink=True)
    info["regions"] = {}
    return info


def build_nan_vertex(resolution):
    """The plane scene plus a triangle with a NaN vertex coordinate."""
    info = build_plane_point(resolution)
    mesh_object("NaNTriangle", [(0.5, 0.5, 0.5), (float("nan"), 0.7, 0.5), (0.5, 0.9, 0.5)],
                [(0, 1, 2)], diffuse("Bad", WHITE))
    return info


def build_empty_mesh(resolution):
    """The plane scene plus an object whose mesh has no vertices at all."""
    info = build_plane_point(resolution)
    mesh_object("EmptyMesh", [], [], None)
    return info


def build_odd_file(resolution):
    """The plane scene plus what real files hold: an object without geometry (an empty), a
    curve without points, an empty text, a mesh with an empty material slot, one whose
    material has nodes but no output, one whose shader the engine does not know, an area light
    of zero size and an instance scaled flat (a singular matrix)."""
    info = build_plane_point(resolution)
    scene_collection = bpy.context.scene.collection
    scene_collection.objects.link(bpy.data.objects.new("Empty", None))
    curve = bpy.data.curves.new("NoPoints", "CURVE")
    scene_collection.objects.link(bpy.data.objects.new("NoPoints", curve))
    text = bpy.data.curves.new("NoText", "FONT")
    text.body = ""
    scene_collection.objects.link(bpy.data.objects.new("NoText", text))
    slot = mesh_object("EmptySlot", [(-0.9, -0.9, 0.3), (-0.7, -0.9, 0.3), (-0.7, -0.7, 0.3)],
                       [(0, 1, 2)], None)
    slot.data.materials.append(None)
    no_output = bpy.data.materials.new("NoOutput")
    no_output.use_nodes = True
    for node in list(no_output.node_tree.nodes):
        if node.type == 'OUTPUT_MATERIAL':
            no_output.node_tree.nodes.remove(node)
    mesh_object("NoOutputMesh", [(0.7, -0.9, 0.3), (0.9, -0.9, 0.3), (0.9, -0.7, 0.3)],
                [(0, 1, 2)], no_output)
    toon = bpy.data.materials.new("Toon")
    toon.use_nodes = True
    nodes = toon.node_tree.nodes
    output = next(n for n in nodes if n.type == 'OUTPUT_MATERIAL')
    shader = nodes.new("ShaderNodeBsdfToon")
    toon.node_tree.links.new(shader.outputs[0], output.inputs["Surface"])
    mesh_object("ToonMesh", [(0.7, 0.7, 0.3), (0.9, 0.7, 0.3), (0.9, 0.9, 0.3)],
                [(0, 1, 2)], toon)
    zero = light("AREA", (0.5, 0.5, 1.0), target=(0.5, 0.5, 0.0), energy=100.0, shape="SQUARE",
                 size=0.0)
    zero.name = "ZeroSizeArea"
    flat = mesh_object("FlatInstance", [(-0.9, 0.7, 0.3), (-0.7, 0.7, 0.3), (-0.7, 0.9, 0.5)],
                       [(0, 1, 2)], diffuse("FlatWhite", WHITE))
    flat.scale = (1.0, 0.0, 1.0)
    return info


# ----------------------------------------------------------------------------- light probes
# Small scenes for measuring Cycles' light units (blender_harness.py measure-lights).

def _probe_plane(resolution):
    clear_scene(resolution)
    quad("Plane", _rect_z(0.0, -9.0, 11.0, -8.0, 12.0), diffuse("White", WHITE), (0, 0, 1))
    camera((0.0, 0.0, 5.0), (0.0, 0.0, 0.0), ortho_scale=4.0)
    half = 2.0 * 4.0 / resolution
    return {"regions": {"foot": _rect_z(0.0, -half, half, -half, half)}}


PROBE_TILT_DEG = 40.0


def build_probe_spot_tilted(resolution):
    """A spot 2 m above the origin, 150 degree cone, blend 0, axis tilted 40 degrees."""
    info = _probe_plane(resolution)
    t = math.radians(PROBE_TILT_DEG)
    light("SPOT", (0.0, 0.0, 2.0), target=(2.0 * math.tan(t), 0.0, 0.0), energy=1000.0,
          radius=0.0, spot_size=math.radians(150.0), spot_blend=0.0)
    return info


def build_probe_spot_axis(resolution):
    """The same spot pointing straight down (the foot is on its axis)."""
    info = _probe_plane(resolution)
    light("SPOT", (0.0, 0.0, 2.0), target=(0.0, 0.0, 0.0), energy=1000.0, radius=0.0,
          spot_size=math.radians(150.0), spot_blend=0.0)
    return info


def build_probe_point(resolution):
    info = _probe_plane(resolution)
    light("POINT", (0.0, 0.0, 2.0), energy=1000.0, radius=0.0)
    return info


def build_probe_area(resolution):
    """A 2 cm square area light, 1000 W, 2 m above the origin, facing down."""
    info = _probe_plane(resolution)
    lamp = light("AREA", (0.0, 0.0, 2.0), target=(0.0, 0.0, 0.0), energy=1000.0,
                 shape="SQUARE", size=0.02)
    lamp.visible_camera = False
    return info


def build_probe_sun(resolution):
    """A sun of strength 3 straight down."""
    info = _probe_plane(resolution)
    light("SUN", (0.0, 0.0, 3.0), target=(0.0, 0.0, 0.0), energy=3.0, radius=0.0)
    return info


def _two_rooms(resolution, thickness):
    """Two rooms, open to the (black) sky, side by side along x and parted by one wall of
    ``thickness`` m: a spot lights the room at -x; no light reaches the room at +x in Cycles,
    directly or after one bounce (every path over the wall would pass above the rooms' walls,
    and nothing is up there to bounce from). An orthographic camera looks down on both.
    """
    clear_scene(resolution)
    white = diffuse("White", WHITE)
    h, half = 1.5, thickness / 2.0
    walls = dict(floor=white, ceiling=None, left=white, right=white, back=white, front=white)
    room(-2.0, -half, -1.0, 1.0, 0.0, h, walls, skip=("ceiling",))
    room(half, 2.0, -1.0, 1.0, 0.0, h, walls, skip=("ceiling",))
    quad("WallTop", _rect_z(h, -half, half, -1.0, 1.0), white, (0.0, 0.0, h + 1.0))
    light("SPOT", (-0.6, 0.0, 1.3), target=(-0.6, 0.0, 0.0), energy=300.0, radius=0.0,
          spot_size=math.radians(120.0), spot_blend=0.1)
    # From above and in front: both floors and both back walls (which leaked light reaches).
    camera((0.0, -3.2, 4.6), (0.0, 0.1, 0.4), angle_deg=62.0)
    e = 0.05  # keep region patches off the seams
    return {"regions": {"lit_floor": _rect_z(0.0, -2.0 + e, -half - e, -1.0 + e, 1.0 - e),
                        "lit_back": _rect_y(1.0, -2.0 + e, -half - e, e, h - e),
                        "unlit_floor": _rect_z(0.0, half + e, 2.0 - e, -1.0 + e, 1.0 - e),
                        "unlit_back": _rect_y(1.0, half + e, 2.0 - e, e, h - e)}}


def build_thin_wall_10cm(resolution):
    return _two_rooms(resolution, 0.10)


def build_thin_wall_1cm(resolution):
    return _two_rooms(resolution, 0.01)


BUILDERS = {name[len("build_"):]: fn for name, fn in globals().items()
            if name.startswith("build_") and callable(fn)}
