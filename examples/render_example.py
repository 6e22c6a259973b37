"""Render the Cornell box example with the RSM engine from this checkout and write a PNG.

    python examples/render_example.py [SCENE.blend [OUTPUT.png]]        (with the bpy module)
    blender -b --python examples/render_example.py [-- SCENE.blend [OUTPUT.png]]

Defaults: examples/cornell_box.blend -> examples/out/cornell_box.png. Exits with status 1 when
no image was written (the engine's error is printed by Blender).
"""

import os
import sys
import time

import bpy

HERE = os.path.dirname(os.path.abspath(__file__))
ADDON_DIR = os.path.join(os.path.dirname(HERE), "addon")


def script_args():
    """Arguments meant for this script: after '--' under Blender, else after the script."""
    argv = sys.argv
    if "--" in argv:
        return argv[argv.index("--") + 1:]
    return argv[1:] if argv and argv[0].endswith(".py") else []


def main():
    args = script_args()
    blend = os.path.abspath(args[0] if args else os.path.join(HERE, "cornell_box.blend"))
    output = os.path.abspath(args[1] if len(args) > 1
                             else os.path.join(HERE, "out", "cornell_box.png"))
    if ADDON_DIR not in sys.path:
        sys.path.insert(0, ADDON_DIR)
    import rsm_render
    rsm_render.register()
    try:
        bpy.ops.wm.open_mainfile(filepath=blend)
        scene = bpy.context.scene
        scene.render.engine = 'RSM'
        scene.render.image_settings.file_format = 'PNG'
        scene.render.filepath = output
        os.makedirs(os.path.dirname(output), exist_ok=True)
        if os.path.exists(output):
            os.remove(output)  # so that a failed render cannot pass for a new image
        start = time.perf_counter()
        bpy.ops.render.render(write_still=True)
        seconds = time.perf_counter() - start
    finally:
        rsm_render.unregister()
    if not os.path.exists(output):
        print(f"RSM example: no image was written to {output}", file=sys.stderr)
        sys.exit(1)
    print(f"Wrote {output} ({seconds:.2f} s, Blender {bpy.app.version_string})")


if __name__ == "__main__":
    main()
