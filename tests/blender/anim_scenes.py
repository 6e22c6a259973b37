"""Animated test scenes saved as .blend files, and a per-frame memory probe.

Runs inside either Blender (bpy 4.5 module or the Blender 3.4 program):

    python tests/blender/anim_scenes.py -- --save FILE.blend [--res 64] [--frames 50]
    blender -b --factory-startup --python tests/blender/anim_scenes.py -- --save FILE.blend ...
        Builds the animated Cornell room (camera orbiting on a Track To constraint, a point
        light moving under the ceiling, keyframed) with RSM as the render engine, and saves it.
    blender -b FILE.blend --python tests/blender/anim_scenes.py -a -- --probe OUT.json
        Before the animation renders, adds a render_post handler that appends, per frame, the
        process's resident memory and glibc's bytes in use to OUT.json (see memory_sample).

The add-on must be enabled in that Blender for --save (the .blend stores engine 'RSM'); this
script enables it from --addon-dir (default: the checkout's addon/) when it is not already.
"""

import ctypes
import json
import math
import os
import sys

import bpy

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, HERE)

import scenes  # noqa: E402  (the helpers only; no existing builder is changed)

ANIM_ROOM = dict(frames=50, light_start=(-0.6, -0.4, 1.8), light_end=(0.6, 0.5, 1.7),
                 camera_start=(-0.5, -0.95, 1.1), camera_end=(0.5, -0.9, 0.9))


def build_anim_room(resolution, frames=ANIM_ROOM["frames"]):
    """The Cornell room at ``resolution``, animated over frames 1..frames.

    The camera slides along the front wall and is aimed by a Track To constraint at an empty
    (so frames depend on constraint evaluation, not only on keyed transforms); the point light
    moves diagonally under the ceiling. Both interpolate linearly, so every frame differs.
    """
    info = scenes._cornell(resolution)
    lamp = scenes.light("POINT", ANIM_ROOM["light_start"], energy=150.0, radius=0.05)
    cam = bpy.context.scene.camera
    target = bpy.data.objects.new("CameraTarget", None)
    bpy.context.scene.collection.objects.link(target)
    target.location = (0.0, 1.0, 0.8)
    cam.rotation_mode = "XYZ"
    constraint = cam.constraints.new("TRACK_TO")
    constraint.target = target
    constraint.track_axis = "TRACK_NEGATIVE_Z"
    constraint.up_axis = "UP_Y"
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, frames
    for obj, start, end in ((lamp, ANIM_ROOM["light_start"], ANIM_ROOM["light_end"]),
                            (cam, ANIM_ROOM["camera_start"], ANIM_ROOM["camera_end"])):
        obj.location = start
        obj.keyframe_insert("location", frame=1)
        obj.location = end
        obj.keyframe_insert("location", frame=frames)
        for fcurve in obj.animation_data.action.fcurves:
            for key in fcurve.keyframe_points:
                key.interpolation = "LINEAR"
    scene.frame_set(1)
    return {**info, "frames": frames}


def _enable_addon(addon_dir):
    if "RSM" in {getattr(c, "bl_idname", "") for c in bpy.types.RenderEngine.__subclasses__()}:
        return
    sys.path.insert(0, addon_dir)
    import rsm_render
    rsm_render.register()


def save_anim_room(path, resolution, frames, addon_dir):
    if "--factory-startup" not in sys.argv:  # the bpy module: start from factory settings
        bpy.ops.wm.read_factory_settings(use_empty=False)
    _enable_addon(addon_dir)
    build_anim_room(resolution, frames)
    scene = bpy.context.scene
    scene.render.engine = "RSM"
    scene.rsm.threads = 2  # the machine's cores; the image is the same for any count
    # Maps sized for a 64 px image: every stage runs, at a fraction of the default's frame time
    # (the default's 1024 shadow map is most of a frame at this size).
    scene.rsm.shadow_map_size = 256
    scene.rsm.map_size = 128
    render = scene.render
    render.use_compositing = False
    render.use_sequencer = False
    render.dither_intensity = 0.0
    render.use_file_extension = True
    render.filepath = "//frames/frame_####"
    render.image_settings.file_format = "OPEN_EXR"
    render.image_settings.color_mode = "RGBA"
    render.image_settings.color_depth = "32"
    render.image_settings.exr_codec = "ZIP"
    scene.view_settings.view_transform = "Standard"
    scene.view_settings.look = "None"
    bpy.ops.wm.save_as_mainfile(filepath=os.path.abspath(path), compress=False)


# ----------------------------------------------------------------------------- memory probe

class _Mallinfo2(ctypes.Structure):
    _fields_ = [(name, ctypes.c_size_t) for name in (
        "arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks",
        "fordblks", "keepcost")]


def _jemalloc_allocated(libc):
    """jemalloc's stats.allocated (bytes the application holds), refreshed by 'epoch'."""
    mallctl = libc.mallctl
    mallctl.argtypes = [ctypes.c_char_p, ctypes.c_void_p, ctypes.POINTER(ctypes.c_size_t),
                        ctypes.c_void_p, ctypes.c_size_t]
    epoch = ctypes.c_uint64(1)
    if mallctl(b"epoch", None, None, ctypes.byref(epoch), ctypes.sizeof(epoch)) != 0:
        return -1
    allocated = ctypes.c_size_t(0)
    size = ctypes.c_size_t(ctypes.sizeof(allocated))
    if mallctl(b"stats.allocated", ctypes.byref(allocated), ctypes.byref(size), None, 0) != 0:
        return -1
    return int(allocated.value)


def _heap_in_use():
    """(bytes the process holds from malloc right now, allocator name), or (-1, name).

    Debian's Blender 3.4 program links jemalloc (its stats.allocated); the bpy module runs in
    a Python on glibc's malloc (mallinfo2: uordblks + hblkhd, the small-block heap in use plus
    the mmap'ed large blocks). Everything the C core allocates comes from malloc
    (rsm_callbacks.alloc is NULL in the binding) and must be freed when rsm_render returns, so
    a core that leaks adds its scratch (hundreds of KiB of maps per frame) here; freed pages
    the allocator keeps do not count, which makes it steadier than the resident size.
    """
    libc = ctypes.CDLL(None)
    if hasattr(libc, "mallctl"):
        return _jemalloc_allocated(libc), "jemalloc"
    if not hasattr(libc, "mallinfo2"):
        return -1, "unknown"
    fn = libc.mallinfo2
    fn.restype = _Mallinfo2
    info = fn()
    return int(info.uordblks + info.hblkhd), "glibc"


def _rss():
    """Resident memory of this process in bytes (VmRSS)."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    return -1


def memory_sample(frame):
    heap, allocator = _heap_in_use()
    return {"frame": frame, "rss": _rss(), "heap": heap, "allocator": allocator}


def install_probe(path):
    samples = []

    def after_frame(scene, *_):
        samples.append(memory_sample(scene.frame_current))
        with open(path, "w") as f:
            json.dump(samples, f)

    bpy.app.handlers.render_post.append(after_frame)


def main():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    import argparse
    p = argparse.ArgumentParser(prog="anim_scenes.py")
    p.add_argument("--save")
    p.add_argument("--probe")
    p.add_argument("--res", type=int, default=64)
    p.add_argument("--frames", type=int, default=ANIM_ROOM["frames"])
    p.add_argument("--addon-dir", default=os.path.join(REPO, "addon"))
    a = p.parse_args(argv)
    if a.save:
        save_anim_room(a.save, a.res, a.frames, a.addon_dir)
        print(f"SAVED {a.save}")
        sys.stdout.flush()
        os._exit(0)  # the bpy module can hang in its exit handlers
    if a.probe:
        install_probe(a.probe)


if __name__ == "__main__":
    main()
