"""Time of a render whose materials are node chains (material programs) against the same
render with plain diffuse materials and with one plain texture each, side by side in one run.

    .venv/bin/python bench/material_cost.py [--res 256] [--repeat 5] [--set indirect=0]
    .venv/bin/python bench/material_cost.py --save scene.pkl     # export once, for callgrind
    valgrind --tool=callgrind --toggle-collect=rsm_render \\
        .venv/bin/python bench/material_cost.py --load scene.pkl --only nodes

The scene is tests/blender/program_scenes.py's twelve tiles of node-chain materials (image
textures through Mapping, Mix, Hue/Saturation, ColorRamp, Math, Separate/Combine, Checker
and Gradient) as the back wall of a room whose other walls have node materials too, lit by a
spot, built and exported in this process by the pip bpy (Blender 4.5). Its variants
share the geometry and lights: "nodes" as exported (a program per material), "texture" (the
same tiles, each the plain colour image: today's fast path) and "diffuse" (constant grey
albedos, no texture). The three render alternately, one thread, with the add-on's default
settings (indirect light on) unless --set changes them; the medians of their CPU times and
their ratios to "diffuse" are printed (issue 13's target: nodes within 1.3 x diffuse).
"""

import argparse
import os
import pickle
import statistics
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
sys.path[:0] = [os.path.join(REPO, "addon"), os.path.join(REPO, "tests", "blender")]


def export_node_scene(res):
    """program_scenes.build_node_materials exported by the add-on (the pip bpy)."""
    import bpy  # noqa: PLC0415 (only when exporting)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    import program_scenes  # noqa: PLC0415
    import rsm_render  # noqa: PLC0415
    from rsm_render import export  # noqa: PLC0415
    rsm_render.register()
    program_scenes.build_node_materials(res)
    _room_around(bpy, program_scenes)
    warnings = []
    scene = export.export_scene(bpy.context.evaluated_depsgraph_get(), warnings.append)
    if warnings:
        print("export warnings:", *warnings, sep="\n  ")
    return scene


def _room_around(bpy, program_scenes):
    """Walls, floor and ceiling (node materials too) around the tiles, lit by a spot from the
    camera's side, seen by a perspective camera: a room whose bounce light matters, so that
    the materials are read by the bounce and the light maps as well as by the camera."""
    import math  # noqa: PLC0415
    import scenes  # noqa: PLC0415
    mats = [m for m in bpy.data.materials if m.users]
    half = program_scenes.WIDTH / 2
    walls = (((0, -half, 0), (0, 0, 0), 0), ((0, -half, 2 * half), (math.pi, 0, 0), 1),
             ((-half, -half, half), (0, math.pi / 2, 0), 2),
             ((half, -half, half), (0, -math.pi / 2, 0), 3))
    for (x, y, z), rotation, k in walls:
        bpy.ops.mesh.primitive_plane_add(size=2 * half, location=(x, y, z - half),
                                         rotation=rotation)
        bpy.context.active_object.data.materials.append(mats[(3 * k + 1) % len(mats)])
    for obj in [o for o in bpy.data.objects if o.type in ('LIGHT', 'CAMERA')]:
        bpy.data.objects.remove(obj, do_unlink=True)
    scenes.camera((0.0, -2 * half + 0.1, 0.0), (0.0, 0.0, 0.0), angle_deg=70.0)
    scenes.light("SPOT", (0.5, -half, 0.8), target=(0.0, 0.0, -0.5), energy=400.0,
                 radius=0.1, spot_size=1.6)


def variants(nodes):
    """{name: scene dict}: the exported node materials, one plain texture each, and grey."""
    plain = {k: v for k, v in nodes.items()
             if k not in ("mat_program", "program", "prog_uvs", "prog_generated", "prog_object")}
    n_mat = len(plain["mat_albedo"])
    texture = dict(plain, mat_texture=np.zeros(n_mat, np.int32), uvs=nodes["prog_uvs"][0])
    diffuse = dict(plain, mat_albedo=np.full((n_mat, 3), 0.5, np.float32),
                   mat_texture=np.full(n_mat, -1, np.int32))
    return {"diffuse": diffuse, "texture": texture, "nodes": nodes}


def parse_set(items):
    out = {}
    for item in items:
        key, value = item.split("=", 1)
        out[key] = float(value) if "." in value else int(value)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--res", type=int, default=256)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--set", nargs="*", default=[], help="settings to change, key=value")
    ap.add_argument("--save", help="export the scene into this pickle and stop")
    ap.add_argument("--load", help="the scene from this pickle (no Blender needed)")
    ap.add_argument("--only", choices=("diffuse", "texture", "nodes"),
                    help="render this variant once (for callgrind) and stop")
    args = ap.parse_args()
    if args.load:
        with open(args.load, "rb") as f:
            nodes = pickle.load(f)
    else:
        nodes = export_node_scene(args.res)
    if args.save:
        with open(args.save, "wb") as f:
            pickle.dump(nodes, f)
        return
    from rsm_render import core  # noqa: PLC0415 (after bpy, which the add-on needs first)
    settings = dict({"width": args.res, "height": args.res, "threads": 1}, **parse_set(args.set))
    scenes = variants(nodes)
    if args.only:
        core.render(scenes[args.only], settings, outputs=["combined"])
        return
    times = {name: [] for name in scenes}
    for _ in range(args.repeat):
        for name, scene in scenes.items():
            t0 = time.process_time()
            core.render(scene, settings, outputs=["combined"])
            times[name].append(time.process_time() - t0)
    base = statistics.median(times["diffuse"])
    print(f"load average {os.getloadavg()[0]:.2f}; settings {settings}")
    for name in scenes:
        median = statistics.median(times[name])
        print(f"{name:8s} median CPU {median:.3f} s  ratio to diffuse {median / base:.3f}")


if __name__ == "__main__":
    main()
