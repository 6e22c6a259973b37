"""Render a frame range of a .blend with the RSM engine from Blender as a Python module.

    python farm/render_chunk.py FILE.blend START END [--output PATTERN] [--addon rsm_render]

What ``blender -b FILE.blend --addons rsm_render -s START -e END -a`` does with the Blender
program, for the bpy module (``pip install bpy``), which has no command line: enable the
add-on (installed in the user scripts, e.g. BLENDER_USER_SCRIPTS=DIR with DIR/addons/rsm_render
from the add-on zip), open the file, render START..END with the file's output settings (or
PATTERN, '#' for the frame digits, '//' for the file's folder) and write each frame. Exits
with 1 when the add-on does not enable or a frame fails.
"""

import argparse
import os
import sys


def render_range(blend, start, end, output=None, addon="rsm_render", before_render=None):
    """Render frames start..end of blend; before_render(scene) runs just before (optional)."""
    import bpy
    import addon_utils  # importable once bpy is

    if addon:
        errors = []
        module = addon_utils.enable(addon, default_set=True, handle_error=errors.append)
        if module is None:
            raise RuntimeError(f"add-on {addon!r} did not enable: "
                               + (str(errors[-1]) if errors else "not found in the scripts "
                                  "path (set BLENDER_USER_SCRIPTS to the folder holding "
                                  "addons/" + addon + ")"))
    bpy.ops.wm.open_mainfile(filepath=os.path.abspath(blend), load_ui=False)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = int(start), int(end)
    if output:
        scene.render.filepath = output
    if before_render is not None:
        before_render(scene)
    bpy.ops.render.render(animation=True)


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("blend")
    p.add_argument("start", type=int)
    p.add_argument("end", type=int)
    p.add_argument("--output")
    p.add_argument("--addon", default="rsm_render")
    a = p.parse_args(argv)
    try:
        render_range(a.blend, a.start, a.end, a.output, a.addon)
    except RuntimeError as error:  # the engine's ERROR reports, or the add-on
        print(f"render_chunk: {error}", file=sys.stderr)
        code = 1
    else:
        code = 0
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)  # Blender as a module can hang in its exit handlers


if __name__ == "__main__":
    main()
