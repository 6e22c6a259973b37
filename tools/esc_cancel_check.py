"""Check by hand, in Blender with a window, that Esc stops an RSM render within a second.

    tools/esc_cancel_check.sh     # runs this under Xvfb and presses Esc with xdotool

Opens the example Cornell box, makes it slow on purpose (2048 x 2048, 64 camera samples, 4000
gather samples, no interpolation), starts an F12 render (INVOKE_DEFAULT, the render job Esc
cancels) and writes to the file named after "--", one 'event seconds' per line: when the
render started, when Blender's test_break first said stop, when the engine's render() returned,
and when Blender reported the render cancelled or complete.
"""

import os
import sys
import time

import bpy

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ARGS = sys.argv[sys.argv.index("--") + 1:]
LOG = ARGS[0]
ENGINE = ARGS[1] if len(ARGS) > 1 else "RSM"  # CYCLES: the same check of Cycles, to compare
sys.path.insert(0, os.path.join(REPO, "addon"))

import rsm_render  # noqa: E402

rsm_render.register()

# When our engine's render() returns, apart from when Blender's handlers hear of it.
_render = rsm_render.engine.RSMRenderEngine.render


def _timed_render(self, depsgraph):
    try:
        _render(self, depsgraph)
    finally:
        log("engine-returned")


rsm_render.engine.RSMRenderEngine.render = _timed_render

# When Blender first tells the engine to stop: the engine's progress callback (which asks
# test_break every 50 ms) first returns True.
_core_render = rsm_render.core.render


def _logged_core_render(scene, settings, progress=None, **kwargs):
    told = []

    def logged(fraction):
        stop = progress(fraction)
        if stop and not told:
            told.append(True)
            log("test_break")
        return stop

    return _core_render(scene, settings, progress=logged if progress else None, **kwargs)


rsm_render.core.render = _logged_core_render
bpy.ops.wm.open_mainfile(filepath=os.path.join(REPO, "examples", "cornell_box.blend"))


def log(event):
    with open(LOG, "a") as f:
        f.write(f"{event} {time.time():.3f}\n")


def on_cancel(*_):
    log("cancel")


def on_complete(*_):
    log("complete")


def start():
    scene = bpy.context.scene
    scene.render.engine = ENGINE
    scene.cycles.samples = 4096
    scene.cycles.device = "CPU"
    scene.render.resolution_x = scene.render.resolution_y = 2048
    scene.render.resolution_percentage = 100
    scene.rsm.aa_samples = 64
    scene.rsm.samples = 4000
    scene.rsm.interpolation = False
    bpy.app.handlers.render_cancel.append(on_cancel)
    bpy.app.handlers.render_complete.append(on_complete)
    log("start")
    bpy.ops.render.render('INVOKE_DEFAULT')
    return None


bpy.app.timers.register(start, first_interval=2.0)
