"""Render a feature-test scene (feature_scenes.py) with Cycles or RSM into a multilayer EXR.

Runs inside either Blender, like render_scene.py (whose setup it reuses):
    python tests/blender/render_features.py -- --scene NAME --engine CYCLES|RSM --res 64 \
        --out FILE.exr [--passes use_pass_z,use_pass_normal,...] [--samples N] [--bounces N]
        [--set key=value ...]
    python tests/blender/render_features.py -- --preview MATERIAL_KIND --out FILE.npz

The EXR is Blender's own multilayer OPEN_EXR_MULTILAYER file (32-bit float, uncompressed),
holding every pass the view layer has turned on; a JSON file FILE.json beside it holds the
scene's info, the camera's world matrix and ortho scale, and Blender's version.

--preview renders the material preview of a new material (Properties editor thumbnail) with
the RSM engine through material.preview_ensure() and saves the preview's pixels into FILE.npz.

Exit status as render_scene.py: 0 rendered, 2 the render failed, 3 an exception, 4 bad args.
"""

import argparse
import json
import os
import sys
import time
import traceback

import bpy
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import feature_scenes  # noqa: E402
import render_scene as rs  # noqa: E402


def parse_args(argv):
    argv = argv[argv.index("--") + 1:] if "--" in argv else []
    p = argparse.ArgumentParser(prog="render_features.py")
    p.add_argument("--scene", choices=sorted(feature_scenes.BUILDERS))
    p.add_argument("--engine", choices=("CYCLES", "RSM"), default="RSM")
    p.add_argument("--res", type=int, default=64)
    p.add_argument("--out", required=True)
    p.add_argument("--bounces", type=int, default=0)
    p.add_argument("--samples", type=int, default=16)
    p.add_argument("--passes", default="", help="comma-separated view layer use_pass_* flags")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--preview", default="", help="render a material preview instead")
    return p.parse_args(argv)


def render_preview(args):
    """The material preview of a grey-blue diffuse material, rendered by RSM."""
    rs.setup_rsm(bpy.context.scene, args.set)
    mat = feature_scenes.scenes.diffuse("Preview", (0.2, 0.4, 0.8))
    t0 = time.perf_counter()
    preview = mat.preview_ensure()
    size = tuple(preview.image_size)
    if size[0] * size[1] == 0:
        rs._fail("the material preview has no image (preview_ensure made none)")
    pixels = np.empty(size[0] * size[1] * 4, dtype=np.float32)
    preview.image_pixels_float.foreach_get(pixels)
    seconds = time.perf_counter() - t0
    np.savez_compressed(args.out, image=pixels.reshape(size[1], size[0], 4), seconds=seconds,
                        version=bpy.app.version_string)
    print(f"PREVIEW {size} in {seconds:.3f} s")


def main():
    args = parse_args(sys.argv)
    if "--factory-startup" not in sys.argv:
        bpy.ops.wm.read_factory_settings(use_empty=False)
    if args.preview:
        render_preview(args)
        rs._exit(0)
    if not args.scene:
        rs._fail("--scene is needed", 4)
    info = feature_scenes.BUILDERS[args.scene](args.res)
    scene = bpy.context.scene
    if args.engine == "CYCLES":
        scene.render.engine = "CYCLES"
        rs.setup_cycles(scene, args.bounces, args.samples, 0)
    else:
        rs.setup_rsm(scene, args.set)
    out = os.path.abspath(args.out)
    rs.setup_output(scene, out)
    settings = scene.render.image_settings
    settings.file_format = "OPEN_EXR_MULTILAYER"
    settings.color_depth = "32"
    settings.exr_codec = "NONE"
    view_layer = scene.view_layers[0]
    for flag in filter(None, args.passes.split(",")):
        if not hasattr(view_layer, flag):
            rs._fail(f"the view layer has no {flag!r}", 4)
        setattr(view_layer, flag, True)
    t0 = time.perf_counter()
    try:
        bpy.ops.render.render(write_still=True)
    except RuntimeError as error:
        rs._fail(str(error).strip().replace("\n", " | "))
    seconds = time.perf_counter() - t0
    if not os.path.exists(out):
        rs._fail(f"the {args.engine} render wrote no image")
    cam = scene.camera
    meta = dict(info=info, seconds=seconds, version=bpy.app.version_string,
                camera_matrix=[list(row) for row in cam.matrix_world],
                ortho_scale=cam.data.ortho_scale, view_layer=view_layer.name)
    with open(out + ".json", "w") as f:
        json.dump(meta, f, default=list)
    print(f"RENDERED {args.scene} {args.engine} in {seconds:.3f} s -> {out}")
    rs._exit(0)


if __name__ == "__main__":
    try:
        main()
    except SystemExit as exit_:
        rs._exit(4 if exit_.code else 0)
    except BaseException:
        traceback.print_exc()
        rs._fail("exception in render_features.py", 3)
