"""Cycles' own Sky Texture, as a panorama: run in Blender (bpy 4.5 or ``blender -b``), it renders
an equirectangular camera at 512 x 256 (one box-filtered pixel each) of the world alone, first
lit by a map that encodes each direction as its colour (so that each pixel's direction is
known whatever the camera's conventions), then by each sky of SKIES, and writes them to an
.npz: ``directions`` (H, W, 3) and one (H, W, 3) image per sky. tests/test_sky_model.py
compares them with the core's maps of the same skies.

    blender -b --factory-startup --python sky_panorama.py -- OUT.npz
"""

import json
import math
import os
import sys
import tempfile

import bpy
import numpy as np

W, H = 512, 256
# name -> (samples, the Sky Texture's settings). The disc needs many samples: it covers one or
# two pixels, whose box filter Cycles estimates by the share of samples that hit it; only the
# pixels within SUN_BORDER of the sun's are rendered for it (the others are black).
SKIES = {
    "nishita": (16, dict(sky_type="NISHITA", sun_disc=False, sun_elevation=0.5236,
                         sun_rotation=1.0)),
    "nishita_settings": (16, dict(sky_type="NISHITA", sun_disc=False, sun_elevation=0.1745,
                                  sun_rotation=-2.0, altitude=2000.0, air_density=1.5,
                                  dust_density=3.0, ozone_density=0.5)),
    "nishita_disc": (1024, dict(sky_type="NISHITA", sun_disc=True, sun_elevation=0.5236,
                                sun_rotation=1.0)),
    "preetham": (16, dict(sky_type="PREETHAM", sun_direction=(0.3, -0.6, 0.5),
                          turbidity=3.0)),
}


SUN_BORDER = 10  # pixels (0.7 degrees each)


def sun_border(scene, directions, settings):
    """Limit the render to the pixels around a Nishita sun's direction."""
    e, r = settings["sun_elevation"], settings["sun_rotation"]
    sun = np.array([math.cos(e) * math.sin(r), math.cos(e) * math.cos(r), math.sin(e)])
    d = directions / np.linalg.norm(directions, axis=-1, keepdims=True)
    y, x = np.unravel_index(np.argmax(d @ sun), d.shape[:2])  # row 0 at the bottom
    scene.render.use_border = True
    scene.render.use_crop_to_border = False
    scene.render.border_min_x = max(x - SUN_BORDER, 0) / W
    scene.render.border_max_x = min(x + SUN_BORDER + 1, W) / W
    scene.render.border_min_y = max(y - SUN_BORDER, 0) / H
    scene.render.border_max_y = min(y + SUN_BORDER + 1, H) / H


def setup():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.engine = 'CYCLES'
    scene.cycles.use_denoising = False
    scene.cycles.pixel_filter_type = 'BOX'
    scene.cycles.filter_width = 1.0
    scene.render.resolution_x, scene.render.resolution_y = W, H
    scene.render.resolution_percentage = 100
    scene.view_settings.view_transform = 'Standard'
    cam = bpy.data.cameras.new("Panorama")
    cam.type = 'PANO'
    if bpy.app.version >= (4, 0, 0):
        cam.panorama_type = 'EQUIRECTANGULAR'
    else:
        cam.cycles.panorama_type = 'EQUIRECTANGULAR'
    ob = bpy.data.objects.new("Panorama", cam)
    scene.collection.objects.link(ob)
    ob.rotation_euler = (math.pi / 2, 0.0, -math.pi / 2)
    scene.camera = ob
    world = bpy.data.worlds.new("World")
    world.use_nodes = True
    scene.world = world
    return scene, world.node_tree


def render(scene, samples, path):
    scene.cycles.samples = samples
    scene.render.filepath = path
    scene.render.image_settings.file_format = 'OPEN_EXR'
    scene.render.image_settings.color_depth = '32'
    bpy.ops.render.render(write_still=True)
    image = bpy.data.images.load(path)
    pixels = np.array(image.pixels[:], dtype=np.float32).reshape(H, W, 4)[..., :3]
    bpy.data.images.remove(image)
    return pixels


def main():
    out = sys.argv[sys.argv.index("--") + 1]
    scene, tree = setup()
    background = tree.nodes["Background"]
    tmp = os.path.join(tempfile.mkdtemp(), "panorama.exr")
    # Each direction as its colour (+2, to stay positive), in Blender's equirectangular layout.
    w, h = 1024, 512
    phi = (0.5 - (np.arange(w) + 0.5) / w)[None, :] * 2.0 * math.pi
    lat = ((np.arange(h) + 0.5) / h - 0.5)[:, None] * math.pi
    d = np.stack(np.broadcast_arrays(np.cos(lat) * np.cos(phi), np.cos(lat) * np.sin(phi),
                                     np.sin(lat)), axis=-1) + 2.0
    image = bpy.data.images.new("Directions", w, h, alpha=False, float_buffer=True)
    image.pixels.foreach_set(np.concatenate([d, np.ones((h, w, 1))], -1).astype(np.float32).ravel())
    env = tree.nodes.new("ShaderNodeTexEnvironment")
    env.image = image
    tree.links.new(env.outputs["Color"], background.inputs["Color"])
    results = {"directions": render(scene, 16, tmp) - 2.0}
    tree.nodes.remove(env)
    for name, (samples, settings) in SKIES.items():
        sky = tree.nodes.new("ShaderNodeTexSky")  # a new node: the others' settings at defaults
        for key, value in settings.items():
            setattr(sky, key, value)
        tree.links.new(sky.outputs["Color"], background.inputs["Color"])
        if settings.get("sun_disc"):
            sun_border(scene, results["directions"], settings)
        results[name] = render(scene, samples, tmp)
        scene.render.use_border = False
        tree.nodes.remove(sky)
    np.savez(out, skies=json.dumps({k: v[1] for k, v in SKIES.items()}), **results)
    sys.stdout.flush()
    os._exit(0)


if __name__ == "__main__":
    main()
