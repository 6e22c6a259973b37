"""Open Blender with a window, show the example Cornell box in Rendered shading with the RSM
engine, orbit the view once (a redraw with a new view), and save a screenshot.

    xvfb-run -a -s "-screen 0 1280x800x24" \
        blender --factory-startup --python tools/viewport_screenshot.py -- /tmp/viewport.png \
        [camera] [SECONDS]

"camera" looks through the scene camera (the view F12 renders) instead of a free view;
SECONDS (default 4) is how long the passes run before the screenshot.

For looking at the viewport path by eye (there is no GPU drawing in background mode). Prints
the engine's viewport status line ("RSM sample k/8 | t s") as it goes and quits after the
screenshot, once the viewport's worker thread has stopped after leaving Rendered shading;
exits with 1 if no screenshot was written or the thread goes on.
"""

import os
import sys
import threading
import time

import bpy

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ARGS = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
OUT = ARGS[0] if ARGS else "/tmp/viewport.png"
CAMERA = "camera" in ARGS[1:]
SECONDS = float(next((a for a in ARGS[1:] if a.replace(".", "").isdigit()), 4.0))
sys.path.insert(0, os.path.join(REPO, "addon"))

import rsm_render  # noqa: E402

rsm_render.register()
bpy.ops.wm.open_mainfile(filepath=os.path.join(REPO, "examples", "cornell_box.blend"))

STEPS = {"n": 0}


def view3d():
    for window in bpy.context.window_manager.windows:
        for area in window.screen.areas:
            if area.type == 'VIEW_3D':
                region = next(r for r in area.regions if r.type == 'WINDOW')
                return window, area, region
    raise RuntimeError("no 3D View in the default screen")


def override(window, area, region):
    return dict(window=window, screen=window.screen, area=area, region=region)


def step():
    window, area, region = view3d()
    space = area.spaces.active
    n = STEPS["n"]
    STEPS["n"] += 1
    if n == 0:
        bpy.context.scene.render.engine = 'RSM'
        space.shading.type = 'RENDERED'
        space.overlay.show_overlays = True
        space.region_3d.view_perspective = 'PERSP'
        # Look into the open front of the box from a bit above.
        from mathutils import Euler, Vector
        space.region_3d.view_location = Vector((0.0, 0.0, 1.0))
        space.region_3d.view_rotation = Euler((1.35, 0.0, 0.25)).to_quaternion()
        space.region_3d.view_distance = 5.0
        area.tag_redraw()
        return 1.0
    if n == 1:  # a new view: the passes restart
        from mathutils import Euler
        if CAMERA:
            space.region_3d.view_perspective = 'CAMERA'
        else:
            space.region_3d.view_rotation = Euler((1.35, 0.0, -0.2)).to_quaternion()
        area.tag_redraw()
        return SECONDS
    if n == 2:
        if os.path.exists(OUT):
            os.remove(OUT)
        with bpy.context.temp_override(**override(window, area, region)) \
                if hasattr(bpy.context, "temp_override") else _nullcontext():
            if hasattr(bpy.context, "temp_override"):
                bpy.ops.screen.screenshot(filepath=OUT)
            else:
                bpy.ops.screen.screenshot(override(window, area, region), filepath=OUT)
        print(f"SCREENSHOT {OUT} exists={os.path.exists(OUT)}", flush=True)
        space.shading.type = 'SOLID'  # leave Rendered shading: Blender frees the engine
        STEPS["left"] = time.monotonic()
        return 0.2
    alive = any(t.name == "RSM viewport" and t.is_alive() for t in threading.enumerate())
    waited = time.monotonic() - STEPS["left"]
    if alive and waited < 30.0:
        return 0.2
    print(f"VIEWPORT THREAD {'STILL RUNNING' if alive else 'STOPPED'} {waited:.1f} s after "
          "leaving Rendered shading", flush=True)
    code = 0 if os.path.exists(OUT) and not alive else 1
    sys.stdout.flush()
    os._exit(code)


class _nullcontext:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


bpy.app.timers.register(step, first_interval=2.0)
