"""Issue 16's dense interior: a 250k-triangle hall of columns and arches under a barrel
vault, lit by one sun through its windows (tests/blender/dense_scenes.py), rendered at
256 x 256 in Blender 4.5 with the RSM defaults, export to pixels, and where the time goes.

    .venv/bin/python bench/dense_interior.py [--repeat 5] [--cycles]
    .venv/bin/python bench/dense_interior.py --save hall.pkl      # export once, for callgrind
    valgrind --tool=callgrind --toggle-collect=rsm_render \\
        .venv/bin/python bench/dense_interior.py --load hall.pkl

Prints the median render's whole time, its export, core and hand-back, and the core's
stages; with --cycles, Cycles at 16 samples (one diffuse bounce, no denoiser) on the same
scene beside it, in the same run. --save exports the hall (the pip bpy, as the engine does)
with the settings the engine would pass to the core into a pickle and stops; --load renders
that pickle once in the core on one thread (no Blender), e.g. under callgrind, and with
--planes writes the render's combined plane (.npy) for comparing two builds' pixels.
"""

import argparse
import os
import pickle
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
sys.path.insert(0, HERE)

import perf  # noqa: E402

TARGET_S = 0.4  # issue 16: export to pixels, Blender 4.5, 256 x 256


def save(path):
    """The hall exported by the add-on and the engine's settings for it, pickled."""
    sys.path[:0] = [os.path.join(REPO, "addon"), os.path.join(REPO, "tests", "blender")]
    import bpy  # noqa: PLC0415 (only when exporting)
    import dense_scenes  # noqa: PLC0415
    import rsm_render  # noqa: PLC0415
    from rsm_render import export, props  # noqa: PLC0415
    rsm_render.register()
    dense_scenes.build_hall(256)
    scene = bpy.context.scene
    scene.render.resolution_x = scene.render.resolution_y = 256
    scene.render.resolution_percentage = 100
    warnings = []
    depsgraph = bpy.context.evaluated_depsgraph_get()
    settings = props.settings_from_scene(depsgraph.scene_eval)
    scene_dict = export.export_scene(depsgraph, warnings.append)
    if warnings:
        print("export warnings:", *warnings, sep="\n  ")
    with open(path, "wb") as f:
        pickle.dump({"scene": scene_dict, "settings": settings}, f)


def load(path, planes):
    """One render of the pickled hall in the core, one thread."""
    import numpy as np  # noqa: PLC0415
    sys.path.insert(0, os.path.join(REPO, "addon"))
    from rsm_render import core  # noqa: PLC0415
    with open(path, "rb") as f:
        saved = pickle.load(f)
    result = core.render(saved["scene"], dict(saved["settings"], threads=1),
                         outputs=["combined"])
    if planes:
        np.save(planes, result["combined"])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--cycles", action="store_true", help="also Cycles at 16 samples")
    ap.add_argument("--save", help="export the hall into this pickle and stop")
    ap.add_argument("--load", help="render this pickle once in the core, one thread, and stop")
    ap.add_argument("--planes", help="with --load: save the combined plane into this .npy")
    args = ap.parse_args()
    if args.save:
        save(args.save)
        return
    if args.load:
        load(args.load, args.planes)
        return
    spec = {"scene": "hall", "module": "dense_scenes", "res": [256, 256], "repeat": args.repeat}
    rsm = perf.blender_run(dict(spec, engine="RSM"))
    st = rsm["stats"]
    print(f"Hall, {rsm['triangles']} triangles, 256 x 256, RSM defaults, Blender 4.5 "
          f"(median of {args.repeat}; load average {os.getloadavg()[0]:.2f}):")
    print(f"  render {rsm['render_s']:.3f} s (target {TARGET_S} s): export {rsm['export_s']:.3f} s, "
          f"core {rsm['core_s']:.3f} s, hand-back {rsm['handback_s']:.3f} s")
    stages = [(k[len("time_"):], st[k]) for k in perf.STAGES[:-1] + ("time_bounces", "time_total")
              if st.get(k)]
    print("  core stages: " + ", ".join(f"{name} {t:.3f}" for name, t in stages))
    print(f"  peak memory {rsm['peak_rss'] / 2**20:.0f} MiB")
    if args.cycles:
        cyc = perf.blender_run(dict(spec, engine="CYCLES", bounces=1, samples=16, repeat=1))
        print(f"  Cycles 16 spp, 1 bounce, no denoiser: {cyc['render_s']:.3f} s, "
              f"{cyc['render_s'] / rsm['render_s']:.1f}x the RSM render")


if __name__ == "__main__":
    main()
