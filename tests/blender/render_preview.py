"""Render material previews (the Properties editor's sphere thumbnails) with the RSM engine.

Previews are rendered by Blender's preview job, which needs a window manager: this runs in the
Blender 3.4 program with a window (under Xvfb), not with -b, and not in the bpy module (4.5
has no window there). Run:
    xvfb-run -a blender --factory-startup --python tests/blender/render_preview.py -- OUT.npz

For each material of MATERIALS, then an area light and a world, it asks for the preview
(ed.lib_id_generate_preview, which renders the data-block's preview scene with the scene's
engine), waits for it and saves the preview images (N, 128, 128, 4), display-referred floats,
rows bottom to top, into OUT.npz, with their names and whether each RSM render was a preview.
Exits 0 when every preview came, 2 when one did not within the time limit (message after
"RENDER FAILED:").
"""

import os
import sys
import time

import bpy
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.join(REPO, "addon"))

MATERIALS = {"Red": (0.8, 0.05, 0.05), "Blue": (0.05, 0.1, 0.8)}
LIGHT_ENERGY = 5.0                  # W, an area light's preview
WORLD_COLOR = (0.1, 0.3, 0.8)       # a world's preview
TIMEOUT = 60.0  # s for all previews


def _exit(code):
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def main():
    out = sys.argv[sys.argv.index("--") + 1]
    import rsm_render
    rsm_render.register()
    from rsm_render import engine
    renders = []
    render = engine.RSMRenderEngine.render

    def counted(self, depsgraph):
        renders.append(bool(self.is_preview))
        return render(self, depsgraph)
    engine.RSMRenderEngine.render = counted
    bpy.context.scene.render.engine = "RSM"
    materials = []
    for name, color in MATERIALS.items():
        mat = bpy.data.materials.new(name)
        mat.use_nodes = True
        nodes = mat.node_tree.nodes
        nodes.clear()
        bsdf = nodes.new("ShaderNodeBsdfDiffuse")
        bsdf.inputs["Color"].default_value = (*color, 1.0)
        output = nodes.new("ShaderNodeOutputMaterial")
        mat.node_tree.links.new(bsdf.outputs["BSDF"], output.inputs["Surface"])
        materials.append(mat)
    light = bpy.data.lights.new("Preview Light", "AREA")
    light.energy = LIGHT_ENERGY
    world = bpy.data.worlds.new("Preview World")
    world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (*WORLD_COLOR, 1.0)
    materials += [light, world]
    state = {"next": 0, "start": time.time(), "asked": None, "images": [], "last": None}

    def poll():
        if time.time() - state["start"] > TIMEOUT:
            print(f"RENDER FAILED: no preview within {TIMEOUT} s (RSM renders: {renders})",
                  file=sys.stderr)
            _exit(2)
        i = state["next"]
        mat = materials[i]
        if state["asked"] != i:
            state["asked"] = i
            state["renders"] = len(renders)
            window = bpy.context.window_manager.windows[0]
            with bpy.context.temp_override(window=window, id=mat):
                bpy.ops.ed.lib_id_generate_preview()
            return 0.2
        preview = mat.preview
        w, h = preview.image_size if preview else (0, 0)
        if len(renders) == state["renders"] or w * h == 0:
            return 0.2
        # The job hands the image over after the render returns: take it once it is not empty
        # and the same in two polls.
        pixels = np.empty(w * h * 4, dtype=np.float32)
        preview.image_pixels_float.foreach_get(pixels)
        last, state["last"] = state["last"], pixels
        if not pixels.any() or last is None or not np.array_equal(last, pixels):
            return 0.3
        state["last"] = None
        state["images"].append(pixels.reshape(h, w, 4))
        state["next"] += 1
        if state["next"] < len(materials):
            return 0.2
        np.savez_compressed(out, images=np.stack(state["images"]),
                            names=[m.name for m in materials],
                            renders=np.array(renders), version=bpy.app.version_string)
        print(f"PREVIEWS {len(materials)} in {time.time() - state['start']:.1f} s, "
              f"RSM renders {renders}")
        _exit(0)

    bpy.app.timers.register(poll, first_interval=0.5)


if __name__ == "__main__":
    try:
        main()
    except BaseException as error:
        import traceback
        traceback.print_exc()
        print(f"RENDER FAILED: exception in render_preview.py: {error}", file=sys.stderr)
        _exit(3)
