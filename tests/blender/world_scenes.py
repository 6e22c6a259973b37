"""Test scenes lit by the world or by emissive surfaces (built with bpy alone, Blender 3.4 and
4.5, factory startup).

Kept apart from scenes.py: the Cycles references are cached under a hash of the file that
builds their scene, and a scene added here leaves the references of scenes.py's scenes as they
are. The helpers (materials, quads, cameras) are scenes.py's. Each ``build_<name>(resolution)``
returns an ``info`` dict as scenes.py's builders do.
"""

import math

import bpy

import scenes
from feature_scenes import emission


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


# The sky map of world_hdri: its size, and its sun (direction in the map's own frame, angular
# radius and radiance) over a blue sky and a dim ground.
HDRI = {"size": (512, 256), "sun_elevation_deg": 40.0, "sun_azimuth_deg": -70.0,
        "sun_radius_deg": 1.5, "sun_radiance": 2000.0, "mapping_z_deg": 30.0}


def sky_image(name):
    """A float equirectangular image in Blender's layout (u = 0.5 - atan2(y, x) / 2 pi,
    v = 0.5 + asin(z) / pi, row 0 at the bottom): a sky brightening toward the horizon, a dim
    ground, and a small sun disk bright enough to cast sharp shadows."""
    import numpy as np  # noqa: PLC0415 (bpy's own numpy, as scenes need it only here)
    w, h = HDRI["size"]
    u = (np.arange(w) + 0.5) / w
    v = (np.arange(h) + 0.5) / h
    phi = (0.5 - u)[None, :] * 2.0 * math.pi
    lat = (v - 0.5)[:, None] * math.pi
    d = np.stack(np.broadcast_arrays(np.cos(lat) * np.cos(phi), np.cos(lat) * np.sin(phi),
                                     np.sin(lat)), axis=-1)
    up = np.clip(d[..., 2], 0.0, 1.0)[..., None]
    sky = np.array([0.25, 0.45, 0.9]) * (0.35 + 0.65 * (1.0 - up) ** 2) + 0.05
    ground = np.array([0.09, 0.07, 0.05])
    rgb = np.where(d[..., 2:3] > 0.0, sky, ground)
    el, az = math.radians(HDRI["sun_elevation_deg"]), math.radians(HDRI["sun_azimuth_deg"])
    sun = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    in_sun = d @ sun >= math.cos(math.radians(HDRI["sun_radius_deg"]))
    rgb[in_sun] = HDRI["sun_radiance"] * np.array([1.0, 0.93, 0.82])
    pixels = np.concatenate([rgb, np.ones((h, w, 1))], axis=-1).astype(np.float32)
    image = bpy.data.images.new(name, w, h, alpha=False, float_buffer=True)
    image.pixels.foreach_set(pixels.ravel())  # in memory: both renderers read it from there
    return image


def world_environment(image, strength, rotation_z_deg):
    """The world as a Background shader lit by an Environment Texture, turned about z by a
    Mapping node (Vector type) fed by the Generated coordinates."""
    world = bpy.context.scene.world
    nodes, links = world.node_tree.nodes, world.node_tree.links
    background = next(n for n in nodes if n.bl_idname == "ShaderNodeBackground")
    background.inputs["Strength"].default_value = strength
    env = nodes.new("ShaderNodeTexEnvironment")
    env.image = image
    mapping = nodes.new("ShaderNodeMapping")
    mapping.vector_type = "VECTOR"
    mapping.inputs["Rotation"].default_value = (0.0, 0.0, math.radians(rotation_z_deg))
    coords = nodes.new("ShaderNodeTexCoord")
    links.new(coords.outputs["Generated"], mapping.inputs["Vector"])
    links.new(mapping.outputs["Vector"], env.inputs["Vector"])
    links.new(env.outputs["Color"], background.inputs["Color"])
    return world


def build_world_hdri(resolution):
    """world_suzanne's Suzanne and plane under a sky map with a bright sun in it (its own,
    made here), the map turned 30 degrees by a Mapping node: a sharp sun shadow beside the
    sky's soft one."""
    info = build_world_suzanne(resolution)
    world_environment(sky_image("Sky"), 1.0, HDRI["mapping_z_deg"])
    return dict(info, world=None, hdri=HDRI)


def build_cornell_emitter(resolution):
    """The Cornell room (scenes.py's) lit only by an emissive quad just under its ceiling,
    0.5 x 0.5 m, facing down, turned a little: the original Cornell box's light."""
    info = scenes._cornell(resolution)
    lamp = emission("Lamp", (1.0, 0.85, 0.6), 12.0)
    c, h, a = (0.1, 0.15), 0.25, math.radians(12.0)
    ca, sa = math.cos(a) * h, math.sin(a) * h
    corners = [(c[0] + dx * ca - dy * sa, c[1] + dx * sa + dy * ca, 1.98)
               for dx, dy in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    scenes.quad("Lamp", corners, lamp, (0, 0, -1))
    return dict(info, emitter_radiance=(12.0, 10.2, 7.2))


def build_sky_room(resolution):
    """scenes.py's sun room without its sun: lit only by a constant white world through its
    window (the light of an overcast sky indoors: most directions from a surface see walls)."""
    info = scenes.build_sun_room(resolution)
    for ob in [o for o in bpy.data.objects if o.type == "LIGHT"]:
        bpy.data.objects.remove(ob, do_unlink=True)
    world_colour((1.0, 1.0, 1.0), 1.0)
    return dict(info, world=(1.0, 1.0, 1.0))


BUILDERS = {name[len("build_"):]: fn for name, fn in globals().items()
            if name.startswith("build_") and callable(fn)}
