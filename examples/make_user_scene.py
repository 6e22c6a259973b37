"""Build a scene the way a new user would, with Blender's own operators, and save it as .blend.

    python examples/make_user_scene.py OUT.blend [--res N]             (the bpy module)
    blender -b --factory-startup --python examples/make_user_scene.py -- OUT.blend [--res N]

Nothing of this project goes into the file: it starts from Blender's factory scene (its cube,
light and camera), adds primitives with ``bpy.ops.mesh.primitive_*_add``, lights with
``bpy.ops.object.light_add``, gives the floor an image texture (a checker written as a PNG next
to the file and packed into it) and the objects Principled BSDF materials, and keeps the file's
engine and Cycles settings as Blender's defaults leave them except the sample count and the
resolution (kept small for the tests). One material has a Glossy BSDF that RSM does not
simulate, so that the comparison has something to warn about.
"""

import argparse
import math
import os
import sys

import bpy
import numpy as np


def principled(name, color):
    material = bpy.data.materials.new(name)
    material.use_nodes = True
    bsdf = material.node_tree.nodes["Principled BSDF"]
    bsdf.inputs["Base Color"].default_value = (*color, 1.0)
    return material


def checker_image(path, size=64, squares=8):
    """A red and cream checker (asymmetric corner: a flipped texture shows), saved as PNG."""
    image = bpy.data.images.new("checker", size, size)
    ij = np.indices((size, size)) // (size // squares)
    odd = ((ij[0] + ij[1]) % 2).astype(bool)
    pixels = np.empty((size, size, 4), dtype=np.float32)
    pixels[...] = (0.9, 0.85, 0.7, 1.0)
    pixels[odd] = (0.7, 0.08, 0.05, 1.0)
    pixels[:size // squares, :size // squares] = (0.05, 0.2, 0.7, 1.0)
    image.pixels.foreach_set(pixels.reshape(-1))
    image.filepath_raw = path
    image.file_format = "PNG"
    image.save()
    image.pack()
    return image


def node_material(name, node_type, output, target):
    """A Principled material with a node of ``node_type`` whose ``output`` feeds ``target``: a
    Principled BSDF input, or 'Surface' (the node replaces the BSDF). Returns (material, node)."""
    material = bpy.data.materials.new(name)
    material.use_nodes = True
    nodes = material.node_tree.nodes
    node = nodes.new(node_type)
    socket = (nodes["Material Output"].inputs["Surface"] if target == "Surface"
              else nodes["Principled BSDF"].inputs[target])
    material.node_tree.links.new(node.outputs[output], socket)
    return material, node


def assign(material):
    bpy.context.active_object.data.materials.append(material)


def build(path, res):
    bpy.ops.wm.read_factory_settings(use_empty=False)
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.samples = 32
    scene.render.resolution_x = res
    scene.render.resolution_y = res * 3 // 4
    scene.render.resolution_percentage = 100

    # The factory cube stays where it is and gets a material.
    bpy.context.view_layer.objects.active = bpy.data.objects["Cube"]
    assign(principled("Clay", (0.8, 0.45, 0.2)))

    image = checker_image(os.path.join(os.path.dirname(path), "checker.png"))
    bpy.ops.mesh.primitive_plane_add(size=12, location=(0, 0, -1))
    floor, texture = node_material("Checker floor", "ShaderNodeTexImage", "Color", "Base Color")
    texture.image = image
    assign(floor)
    bpy.ops.mesh.primitive_plane_add(size=12, location=(0, 6, 5), rotation=(math.pi / 2, 0, 0))
    assign(principled("Back wall", (0.6, 0.7, 0.6)))
    bpy.ops.mesh.primitive_uv_sphere_add(radius=0.8, location=(2.3, 0.5, -0.2))
    bpy.ops.object.shade_smooth()
    assign(principled("Blue", (0.1, 0.2, 0.8)))
    bpy.ops.mesh.primitive_monkey_add(size=1.4, location=(-2.4, 0.3, -0.1))
    bpy.ops.object.shade_smooth()
    chrome, shader = node_material("Chrome", "ShaderNodeBsdfGlossy", "BSDF", "Surface")
    shader.inputs["Color"].default_value = (0.9, 0.9, 0.9, 1.0)
    assign(chrome)
    bpy.ops.mesh.primitive_cylinder_add(radius=0.4, depth=2.0, location=(0.3, 2.8, 0.0))
    assign(principled("White", (0.85, 0.85, 0.85)))

    # The factory point light, a warm spot, a blue area light and a weak sun.
    light = bpy.data.objects["Light"]
    light.data.energy = 600.0
    bpy.ops.object.light_add(type="SPOT", location=(-3.5, -3.0, 4.0),
                             rotation=(math.radians(45), 0, math.radians(-50)))
    bpy.context.active_object.data.energy = 1500.0
    bpy.context.active_object.data.color = (1.0, 0.8, 0.6)
    bpy.ops.object.light_add(type="AREA", location=(3.0, -1.0, 3.0),
                             rotation=(math.radians(30), math.radians(30), 0))
    bpy.context.active_object.data.energy = 300.0
    bpy.context.active_object.data.size = 1.5
    bpy.context.active_object.data.color = (0.6, 0.7, 1.0)
    bpy.ops.object.light_add(type="SUN", rotation=(math.radians(50), 0, math.radians(30)))
    bpy.context.active_object.data.energy = 1.0

    camera = bpy.data.objects["Camera"]
    camera.location = (0.0, -9.0, 3.2)
    camera.rotation_euler = (math.radians(75), 0.0, 0.0)

    bpy.ops.wm.save_as_mainfile(filepath=path)


def main():
    p = argparse.ArgumentParser(prog="make_user_scene.py", description=__doc__.split("\n")[0])
    p.add_argument("out", help="the .blend to write")
    p.add_argument("--res", type=int, default=160, help="image width in pixels (height 3/4)")
    argv = sys.argv  # under Blender the script's arguments follow '--'
    args = p.parse_args(argv[argv.index("--") + 1:] if "--" in argv else argv[1:])
    path = os.path.abspath(args.out)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    build(path, args.res)
    print(f"Wrote {path} (Blender {bpy.app.version_string})")


if __name__ == "__main__":
    main()
    sys.stdout.flush()
    os._exit(0)  # the bpy module can hang in its exit handlers
