"""Render one test scene with Cycles or the RSM engine and save the linear image as .npz.

Runs inside either Blender:
    python tests/blender/render_scene.py -- --scene NAME --engine CYCLES|RSM --res 256 \
        --out FILE.npz [--bounces 0|1] [--samples N] [--seed N] [--set key=value ...]
    blender -b --factory-startup --python-exit-code 3 --python tests/blender/render_scene.py \
        -- (the same arguments)

The .npz holds: image float32 (H, W, 4), rows bottom to top, linear scene-referred RGBA, as
Blender's render result stores them; seconds (the time of bpy.ops.render.render); version,
engine, scene; with --regions, region_names and regions bool (R, H, W): the pixels that see
each region of the scene's info unoccluded; info (JSON of the scene builder's facts).

Exit status: 0 rendered; 2 the render failed (the engine reported an error, or wrote no
image); 3 an exception in this script (e.g. the add-on does not import); 4 bad arguments. The
message follows "RENDER FAILED:" on stderr. A crash of Blender shows as a negative status (a
signal) to the caller.
"""

import argparse
import json
import os
import sys
import tempfile
import time
import traceback

import bpy
import numpy as np
from mathutils import Vector

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, HERE)

import scenes  # noqa: E402  (needs the path above)


def _exit(code):
    # os._exit: Blender 4.5's bpy module can deadlock in its exit handlers (seen here: a
    # file-closing thread's condition variable), and there is nothing left to clean up.
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def _fail(message, code=2):
    print(f"RENDER FAILED: {message}", file=sys.stderr)
    _exit(code)


def parse_args(argv):
    argv = argv[argv.index("--") + 1:] if "--" in argv else []
    p = argparse.ArgumentParser(prog="render_scene.py")
    p.add_argument("--scene", required=True, choices=sorted(scenes.BUILDERS))
    p.add_argument("--engine", required=True, choices=("CYCLES", "RSM"))
    p.add_argument("--res", type=int, default=256)
    p.add_argument("--out", required=True)
    p.add_argument("--bounces", type=int, default=0)
    p.add_argument("--samples", type=int, default=64)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--regions", action="store_true",
                   help="also store the region masks (needs the camera; about 1 s at 256^2)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="a scene.rsm setting (RSM engine only); repeatable")
    return p.parse_args(argv)


def setup_cycles(scene, bounces, samples, seed):
    c = scene.cycles
    c.device = "CPU"
    c.samples = samples
    c.use_adaptive_sampling = False
    c.seed = seed
    c.use_animated_seed = False
    c.max_bounces = bounces
    c.diffuse_bounces = bounces
    c.glossy_bounces = 0
    c.transmission_bounces = 0
    c.volume_bounces = 0
    c.transparent_max_bounces = 0
    c.caustics_reflective = False
    c.caustics_refractive = False
    c.sample_clamp_direct = 0.0
    c.sample_clamp_indirect = 0.0
    c.light_sampling_threshold = 0.0  # no early termination of shadow rays
    c.use_denoising = False
    if hasattr(c, "use_preview_denoising"):
        c.use_preview_denoising = False
    c.pixel_filter_type = "BOX"
    c.filter_width = 1.0
    if hasattr(c, "use_light_tree"):  # 3.5 and later
        c.use_light_tree = False
    c.film_exposure = 1.0
    scene.render.threads_mode = "AUTO"


def setup_rsm(scene, assignments):
    sys.path.insert(0, os.path.join(REPO, "addon"))
    import rsm_render
    rsm_render.register()
    scene.render.engine = "RSM"
    for item in assignments:
        key, sep, text = item.partition("=")
        if not sep:
            _fail(f"--set {item!r}: expected KEY=VALUE", 4)
        if not hasattr(scene.rsm, key):
            _fail(f"--set {item!r}: scene.rsm has no setting {key!r}", 4)
        current = getattr(scene.rsm, key)
        if isinstance(current, bool):
            value = text.strip().lower() in ("1", "true", "yes", "on")
        elif isinstance(current, int):
            value = int(text)
        elif isinstance(current, float):
            value = float(text)
        else:
            value = text
        setattr(scene.rsm, key, value)


def setup_output(scene, path):
    scene.render.use_compositing = False
    scene.render.use_sequencer = False
    scene.render.film_transparent = False
    scene.render.dither_intensity = 0.0
    scene.render.use_file_extension = False
    scene.render.filepath = path
    s = scene.render.image_settings
    s.file_format = "OPEN_EXR"
    s.color_mode = "RGBA"
    s.color_depth = "32"
    s.exr_codec = "ZIP"
    v = scene.view_settings
    v.view_transform = "Standard"
    v.look = "None"
    v.exposure = 0.0
    v.gamma = 1.0
    v.use_curve_mapping = False


def camera_rays(scene, width, height):
    """World-space origins and unit directions (H, W, 3), rows bottom to top, through the
    pixel centres of the scene camera (perspective or orthographic, shift included)."""
    cam = scene.camera
    frame = [Vector(p) for p in cam.data.view_frame(scene=scene)]
    x0, x1 = min(p.x for p in frame), max(p.x for p in frame)
    y0, y1 = min(p.y for p in frame), max(p.y for p in frame)
    z = frame[0].z
    xs = x0 + (x1 - x0) * (np.arange(width) + 0.5) / width
    ys = y0 + (y1 - y0) * (np.arange(height) + 0.5) / height
    gx, gy = np.meshgrid(xs, ys)
    m = np.array(cam.matrix_world)
    r, t = m[:3, :3], m[:3, 3]
    if cam.data.type == "ORTHO":
        local = np.stack([gx, gy, np.zeros_like(gx)], axis=-1)
        origins = local @ r.T + t
        d = r @ np.array([0.0, 0.0, -1.0])
        directions = np.broadcast_to(d / np.linalg.norm(d), origins.shape)
    else:
        local = np.stack([gx, gy, np.full_like(gx, z)], axis=-1)
        directions = local @ r.T
        directions /= np.linalg.norm(directions, axis=-1, keepdims=True)
        origins = np.broadcast_to(t, directions.shape)
    return origins, directions


def region_masks(scene, regions, width, height):
    """Boolean (R, H, W) masks, rows bottom to top: the pixels whose centre sees each
    rectangular region first along the camera ray, and whose four neighbours do too (so
    that no kept pixel is partly another surface)."""
    names = list(regions)
    if not names:
        return names, np.zeros((0, height, width), dtype=bool)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    origins, directions = camera_rays(scene, width, height)
    clip = scene.camera.data.clip_end
    points = np.full((height, width, 3), np.nan)
    for j in range(height):
        for i in range(width):
            found, location, _n, _i, _o, _m = scene.ray_cast(
                depsgraph, Vector(origins[j, i]), Vector(directions[j, i]), distance=clip)
            if found:
                points[j, i] = location
    masks = []
    for name in names:
        c = np.array(regions[name], dtype=np.float64)
        eu, ev = c[1] - c[0], c[3] - c[0]
        normal = np.cross(eu, ev)
        normal /= np.linalg.norm(normal)
        rel = points - c[0]
        with np.errstate(invalid="ignore"):
            u = rel @ eu / (eu @ eu)
            v = rel @ ev / (ev @ ev)
            hit = (np.abs(rel @ normal) < 1e-3) & (u >= 0) & (u <= 1) & (v >= 0) & (v <= 1)
        inner = hit.copy()
        inner[1:, :] &= hit[:-1, :]
        inner[:-1, :] &= hit[1:, :]
        inner[:, 1:] &= hit[:, :-1]
        inner[:, :-1] &= hit[:, 1:]
        masks.append(inner)
    return names, np.array(masks)


def load_exr(path, width, height):
    image = bpy.data.images.load(path, check_existing=False)
    try:
        if tuple(image.size) != (width, height):
            _fail(f"{path} is {tuple(image.size)}, expected {(width, height)}")
        pixels = np.empty(width * height * 4, dtype=np.float32)
        image.pixels.foreach_get(pixels)
    finally:
        bpy.data.images.remove(image)
    return pixels.reshape(height, width, 4)


def main():
    args = parse_args(sys.argv)
    if "--factory-startup" not in sys.argv:  # the bpy module: start from factory settings
        bpy.ops.wm.read_factory_settings(use_empty=False)
    info = scenes.BUILDERS[args.scene](args.res)
    scene = bpy.context.scene
    if args.engine == "CYCLES":
        scene.render.engine = "CYCLES"
        setup_cycles(scene, args.bounces, args.samples, args.seed)
    else:
        setup_rsm(scene, args.set)
    out_dir = os.path.dirname(os.path.abspath(args.out))
    os.makedirs(out_dir, exist_ok=True)
    fd, exr = tempfile.mkstemp(suffix=".exr", dir=out_dir)
    os.close(fd)
    os.remove(exr)
    setup_output(scene, exr)

    if args.regions:
        names, masks = region_masks(scene, info.get("regions", {}), args.res, args.res)
    else:
        names, masks = [], np.zeros((0, args.res, args.res), dtype=bool)

    t0 = time.perf_counter()
    try:
        bpy.ops.render.render(write_still=True)
    except RuntimeError as error:  # the engine's ERROR reports
        _fail(str(error).strip().replace("\n", " | "))
    seconds = time.perf_counter() - t0
    if not os.path.exists(exr):
        _fail(f"the {args.engine} render wrote no image (no error was reported)")
    try:
        image = load_exr(exr, args.res, args.res)
    finally:
        os.remove(exr)
    np.savez_compressed(
        args.out, image=image, seconds=seconds, version=bpy.app.version_string,
        engine=args.engine, scene=args.scene, region_names=np.array(names, dtype=str),
        regions=masks, info=json.dumps(info, default=list), settings=json.dumps(args.set),
        samples=args.samples, bounces=args.bounces, seed=args.seed)
    print(f"RENDERED {args.scene} {args.engine} {args.res}x{args.res} in {seconds:.3f} s "
          f"with Blender {bpy.app.version_string} -> {args.out}")
    _exit(0)


if __name__ == "__main__":
    try:
        main()
    except SystemExit as exit_:  # argparse
        _exit(4 if exit_.code else 0)
    except BaseException:
        traceback.print_exc()
        _fail("exception in render_scene.py", 3)
