"""Build the Cornell box example scene and save it as a .blend file.

    blender -b --factory-startup --python examples/make_example.py [-- OUTPUT.blend]
    python examples/make_example.py [OUTPUT.blend]          (with the bpy module)

The default output is examples/cornell_box.blend. Save the checked-in file with Blender 3.4:
a file saved by 3.4 opens in 3.4 and in 4.x, not the other way round.

The room is 2 x 2 x 2 m (x from -1 to 1, y from -1 to 1, z from 0 to 2), open towards -y
where the camera looks in; a spot light under the ceiling points down.
"""

import math
import os
import sys

import bpy

HERE = os.path.dirname(os.path.abspath(__file__))
ADDON_DIR = os.path.join(os.path.dirname(HERE), "addon")

# Linear reflectances close to the original Cornell box measurements.
WHITE = (0.73, 0.73, 0.73)
RED = (0.63, 0.065, 0.05)
GREEN = (0.14, 0.45, 0.091)


def script_args():
    """Arguments meant for this script: after '--' under Blender, else after the script."""
    argv = sys.argv
    if "--" in argv:
        return argv[argv.index("--") + 1:]
    return argv[1:] if argv and argv[0].endswith(".py") else []


def diffuse_material(name, color):
    material = bpy.data.materials.new(name)
    material.use_nodes = True
    nodes = material.node_tree.nodes
    nodes.clear()
    output = nodes.new("ShaderNodeOutputMaterial")
    output.location = (300, 0)
    bsdf = nodes.new("ShaderNodeBsdfDiffuse")
    bsdf.inputs["Color"].default_value = (*color, 1.0)
    material.node_tree.links.new(bsdf.outputs["BSDF"], output.inputs["Surface"])
    material.diffuse_color = (*color, 1.0)  # the viewport colour
    return material


def mesh_object(name, vertices, faces, material):
    mesh = bpy.data.meshes.new(name)
    mesh.from_pydata(vertices, [], faces)
    mesh.validate()
    mesh.materials.append(material)
    ob = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(ob)
    return ob


def quad(name, corners, material):
    """One wall; corners counter-clockwise seen from inside the room, so normals face in."""
    return mesh_object(name, corners, [(0, 1, 2, 3)], material)


def box(name, size, location, angle_deg, material):
    """An axis-aligned box of size (sx, sy, sz) standing on z = 0, turned about z."""
    sx, sy, sz = size[0] / 2.0, size[1] / 2.0, size[2]
    vertices = [(x, y, z) for z in (0.0, sz) for y in (-sy, sy) for x in (-sx, sx)]
    faces = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    ob = mesh_object(name, vertices, faces, material)
    ob.location = location
    ob.rotation_euler = (0.0, 0.0, math.radians(angle_deg))
    return ob


def build_scene():
    scene = bpy.context.scene
    white, red, green = (diffuse_material(n, c) for n, c in
                         (("White", WHITE), ("Red", RED), ("Green", GREEN)))

    quad("Floor", [(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)], white)
    quad("Ceiling", [(-1, -1, 2), (-1, 1, 2), (1, 1, 2), (1, -1, 2)], white)
    quad("Back", [(-1, 1, 0), (1, 1, 0), (1, 1, 2), (-1, 1, 2)], white)
    quad("Left", [(-1, -1, 0), (-1, 1, 0), (-1, 1, 2), (-1, -1, 2)], red)
    quad("Right", [(1, -1, 0), (1, -1, 2), (1, 1, 2), (1, 1, 0)], green)
    box("ShortBox", (0.6, 0.6, 0.6), (0.35, -0.3, 0.0), -17.0, white)
    box("TallBox", (0.6, 0.6, 1.2), (-0.35, 0.35, 0.0), 17.0, white)

    light = bpy.data.lights.new("Spot", 'SPOT')
    light.energy = 300.0                 # W
    light.spot_size = math.radians(100.0)
    light.spot_blend = 0.2
    light.shadow_soft_size = 0.05        # m
    light_ob = bpy.data.objects.new("Spot", light)
    light_ob.location = (0.0, 0.0, 1.9)  # unrotated: it points down -Z
    scene.collection.objects.link(light_ob)

    camera = bpy.data.cameras.new("Camera")
    camera.lens = 50.0                   # mm on a 36 mm sensor: the open front fills the frame
    camera.clip_start = 0.1
    camera.clip_end = 100.0
    camera_ob = bpy.data.objects.new("Camera", camera)
    camera_ob.location = (0.0, -3.8, 1.0)
    camera_ob.rotation_euler = (math.radians(90.0), 0.0, 0.0)  # look along +y
    scene.collection.objects.link(camera_ob)
    scene.camera = camera_ob

    world = bpy.data.worlds.new("Black")
    world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.0, 0.0, 0.0, 1.0)
    world.color = (0.0, 0.0, 0.0)
    scene.world = world

    render = scene.render
    render.engine = 'RSM'
    render.resolution_x = render.resolution_y = 512
    render.resolution_percentage = 100
    render.image_settings.file_format = 'PNG'
    # 'Standard' maps linear light straight to sRGB in every Blender version (the default view
    # transform is Filmic in 3.x and AgX in 4.x), so PNGs compare across versions and with
    # Cycles renders of this file.
    scene.view_settings.view_transform = 'Standard'
    scene.view_settings.look = 'None'
    return scene


def main():
    args = script_args()
    output = os.path.abspath(args[0] if args else os.path.join(HERE, "cornell_box.blend"))
    bpy.ops.wm.read_factory_settings(use_empty=True)
    if ADDON_DIR not in sys.path:
        sys.path.insert(0, ADDON_DIR)
    import rsm_render
    rsm_render.register()  # render.engine = 'RSM' needs the engine registered
    try:
        build_scene()
        bpy.ops.wm.save_as_mainfile(filepath=output, compress=True)
    finally:
        rsm_render.unregister()
    print(f"Saved {output} (Blender {bpy.app.version_string})")


if __name__ == "__main__":
    main()
