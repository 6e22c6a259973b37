"""Many lights in Blender 4.5 (issue 19): the Cornell box lit by 400 point lights at 256 x 256
and by 4000 at 1920 x 1080 (tests/blender/many_light_scenes.py), rendered by the RSM engine
with its default settings but one bounce (as the comparisons with Cycles), from the scene to
the pixels of Blender's render result.

    .venv/bin/python bench/many_lights.py [--repeat 3] [--cycles-samples 16] [--only 400|4000]
        [--bounces 1]

Each case runs in a process of its own (bpy): the scene is built, the engine renders it
`repeat` times; printed are the median wall time of bpy.ops.render.render, its parts (the
export, the core, the hand-back to Blender; engine.last_timing), its CPU time over all threads
(what the load of a shared machine changes least), the core's stage times, the
render plan's grouped line, and the peak memory the render added to the process (VmHWM after
less before: export, core and hand-back together, so at least the core's own). With
--cycles-samples N the 1080p case also renders Cycles at N samples and one bounce with two
seeds (cached in bench/out/cache), and prints the relative RMSE and the mean ratio of RSM's image against the first, with
the reference's noise (the two seeds' difference / sqrt 2) taken out in quadrature; the 256
case compares with the tests' cached Cycles reference (tests/blender_harness.py, 256 samples,
two seeds). The machine's load average is printed beside the times: they are wall times.
"""

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
TESTS = os.path.join(REPO, "tests")

CASES = {"400": ("cornell_many_400", 256, 256), "4000": ("cornell_many_4000", 1920, 1080)}


def vm_hwm():
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) * 1024 for line in f if line.startswith("VmHWM:"))


def child(scene_name, width, height, repeat, engine, samples, seed, out, bounces=1):
    """In a bpy process: build, render, write the figures (and the image) to `out`."""
    sys.path[:0] = [os.path.join(TESTS, "blender"), TESTS]
    import bpy  # noqa: PLC0415
    import numpy as np  # noqa: PLC0415
    import many_light_scenes  # noqa: PLC0415
    import render_scene  # noqa: PLC0415
    bpy.ops.wm.read_factory_settings(use_empty=False)
    many_light_scenes.BUILDERS[scene_name](width)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = width, height
    scene.render.resolution_percentage = 100
    if engine == "CYCLES":
        scene.render.engine = "CYCLES"
        render_scene.setup_cycles(scene, 1, samples, seed)
    else:
        render_scene.setup_rsm(scene, [f"bounces={bounces}"])
    fd, exr = tempfile.mkstemp(suffix=".exr")
    os.close(fd)
    render_scene.setup_output(scene, exr)
    base = vm_hwm()
    walls, cpus, timings = [], [], []
    for i in range(repeat):
        t, c = time.perf_counter(), time.process_time()
        bpy.ops.render.render(write_still=i == repeat - 1)
        walls.append(time.perf_counter() - t)
        cpus.append(time.process_time() - c)
        if engine == "RSM":
            from rsm_render import engine as rsm_engine  # noqa: PLC0415
            timings.append(dict(rsm_engine.last_timing))
    figures = {"walls": walls, "cpus": cpus, "growth": vm_hwm() - base}
    if timings:
        last = timings[-1]
        figures.update(export=statistics.median(t["export"] for t in timings),
                       core=statistics.median(t["core"] for t in timings),
                       handback=statistics.median(t["handback"] for t in timings),
                       stats={k: v for k, v in last["stats"].items()
                              if k.startswith("time_") or k in ("lights_summary", "many_rays")})
    image = render_scene.load_exr(exr, width, height)
    os.remove(exr)
    np.save(out + ".npy", image)
    with open(out, "w") as f:
        json.dump(figures, f)


CACHE = os.path.join(HERE, "out", "cache")


def run_child(case, repeat, engine="RSM", samples=0, seed=0, bounces=1):
    """Figures and image of one render in a process of its own; a Cycles render is cached in
    bench/out/cache, keyed by the scene file's and this file's contents and the settings."""
    scene, w, h = CASES[case]
    import numpy as np  # noqa: PLC0415
    cached = None
    if engine == "CYCLES":
        import hashlib  # noqa: PLC0415
        digest = hashlib.sha256()
        for path in (os.path.join(TESTS, "blender", "many_light_scenes.py"),
                     os.path.join(TESTS, "many_light_layout.py"),
                     os.path.join(TESTS, "blender", "scenes.py"),
                     os.path.join(TESTS, "blender", "render_scene.py")):
            with open(path, "rb") as f:
                digest.update(f.read())
        cached = os.path.join(CACHE, f"{scene}-{w}x{h}-s{samples}-seed{seed}-"
                                     f"{digest.hexdigest()[:16]}.npz")
        if os.path.exists(cached):
            data = np.load(cached)
            return json.loads(str(data["figures"])), data["image"]
    fd, out = tempfile.mkstemp(suffix=".json")
    os.close(fd)
    cmd = [sys.executable, os.path.abspath(__file__), "--child", scene, str(w), str(h),
           str(repeat), engine, str(samples), str(seed), out, str(bounces)]
    run = subprocess.run(cmd, capture_output=True, text=True)
    if run.returncode != 0:
        sys.exit(f"{engine} render of {scene} failed:\n{run.stdout[-2000:]}\n{run.stderr[-4000:]}")
    with open(out) as f:
        figures = json.load(f)
    image = np.load(out + ".npy")
    os.remove(out)
    os.remove(out + ".npy")
    if cached:
        os.makedirs(CACHE, exist_ok=True)
        np.savez_compressed(cached, image=image, figures=json.dumps(figures))
    return figures, image


def error_figures(image, ref_a, ref_b):
    sys.path.insert(0, TESTS)
    import blender_harness as bh  # noqa: PLC0415
    noise = bh.noise_estimate(ref_a, ref_b)
    e = bh.rel_rmse(image, ref_a)
    return {"rel_rmse": e, "reference_noise": noise,
            "rel_rmse_noise_out": math.sqrt(max(e * e - noise * noise, 0.0)),
            "mean_ratio": bh.mean_ratio(image, ref_a)}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--cycles-samples", type=int, default=0,
                    help="render the 1080p case's Cycles reference at this many samples (0: no)")
    ap.add_argument("--only", choices=sorted(CASES))
    ap.add_argument("--bounces", type=int, default=1,
                    help="RSM's bounces (the add-on's default is 4; the comparisons take 1)")
    args = ap.parse_args()
    for case in ([args.only] if args.only else list(CASES)):
        scene, w, h = CASES[case]
        load = os.getloadavg()[0]
        fig, image = run_child(case, args.repeat, bounces=args.bounces)
        print(f"{scene} {w}x{h}, RSM ({args.bounces} bounce{'s' * (args.bounces > 1)}), median "
              f"of {args.repeat}: "
              f"{statistics.median(fig['walls']):.2f} s (export {fig['export']:.2f}, core "
              f"{fig['core']:.2f}, hand-back {fig['handback']:.2f}), CPU time (all threads) "
              f"{statistics.median(fig['cpus']):.2f} s; peak memory added "
              f"{fig['growth'] / 2**20:.0f} MiB; load average {load:.2f}")
        st = fig["stats"]
        print("  " + st["lights_summary"] + "; stages: " + ", ".join(
            f"{k[5:]} {v:.2f}" for k, v in st.items() if k.startswith("time_") and v >= 0.005))
        errors = None
        if args.bounces != 1:  # the references are Cycles' at one bounce
            pass
        elif case == "400":
            sys.path.insert(0, TESTS)
            import blender_harness as bh  # noqa: PLC0415
            refs = [bh.render_result("bpy", scene, "CYCLES", bounces=1, seed=s) for s in (0, 1)]
            errors = error_figures(image, refs[0].image, refs[1].image)
            errors["cycles_samples"] = bh.CYCLES_SAMPLES[(scene, 1)]
        elif args.cycles_samples:
            refs = []
            for seed in (0, 1):
                cfig, cimage = run_child(case, 1, "CYCLES", args.cycles_samples, seed)
                refs.append(cimage)
                print(f"  Cycles {args.cycles_samples} samples, seed {seed}: "
                      f"{cfig['walls'][0]:.1f} s")
            errors = error_figures(image, refs[0], refs[1])
            errors["cycles_samples"] = args.cycles_samples
        if errors:
            print(f"  against Cycles ({errors['cycles_samples']} samples, 1 bounce): relative "
                  f"RMSE {errors['rel_rmse']:.4f}, its noise {errors['reference_noise']:.4f}, "
                  f"noise out {errors['rel_rmse_noise_out']:.4f}; mean ratio "
                  f"{errors['mean_ratio']:.4f}")


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        a = sys.argv[2:]
        child(a[0], int(a[1]), int(a[2]), int(a[3]), a[4], int(a[5]), int(a[6]), a[7],
              int(a[8]) if len(a) > 8 else 1)
    else:
        main()
