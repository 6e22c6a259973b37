"""Where the time goes, and how far it is from the targets of issue 8.

    .venv/bin/python bench/perf.py            # everything (about 7 minutes on 2 cores)
    .venv/bin/python bench/perf.py --quick    # the core's parts only, sweeps at small sizes
    .venv/bin/python bench/perf.py --only rays  # one part: core, gather, rays, blender, cycles

Prints, measured side by side in one run:
  1. per-stage times of the core and their scaling with resolution (256^2 to 1920x1080),
     triangles (1k to 1M), lights (1 to 8), gather samples (16 to 1024) and threads (1, 2);
  2. gather throughput (texel evaluations per second per core) against the machine's limit,
     estimated from the bytes and flops one evaluation needs and the measured memory bandwidth;
  3. the ray tracer (Embree) behind the bounce's visibility: its hierarchy's build time for
     100k and 1M triangles (1M also on 1 thread), and what the visibility costs: the same 256x256 Cornell box render
     with visibility none (0), sampled (1, the default, 32 rays a gather) and all samples (2),
     with their ratios to none;
  4. in Blender (pip bpy, one process per render): the whole render, export and hand-back of a
     1920x1080 spot-lit 300k-triangle scene, the export of 1M triangles, and peak memory;
  5. the Cycles time to reach the RSM default's error at 1920x1080 on the Cornell box, over the
     RSM time there.
Core times (each stage's and the wall time) are medians of --repeat runs; the machine may be
shared, so each table's ratios are measured back to back in one run.
"""

import argparse
import json
import math
import os
import resource
import statistics
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
sys.path[:0] = [os.path.join(REPO, "addon"), os.path.join(REPO, "tests")]

import numpy as np  # noqa: E402

STAGES = ("time_raster", "time_plan", "time_rays", "time_shadow", "time_rsm", "time_gather",
          "time_interp", "time_world", "time_emitters", "time_shade", "time_total")
HEAD = ("raster", "plan", "rays", "shadow", "RSM", "gather", "interp", "world", "emitters",
        "shade", "total")

# Targets of issue 8.
TARGET_RENDER_S = 1.0         # 1920x1080, one spot, 400 samples, 512^2 map, 300k triangles
TARGET_GATHER_RATE = 1e9      # texel evaluations per second, both cores
TARGET_EXPORT_S = 0.5         # export of 1M triangles
TARGET_PEAK_BYTES = 1 << 30   # peak memory of that scene
TARGET_CYCLES_RATIO = 20.0    # Cycles time at the RSM default's error / RSM time, 1920x1080
TARGET_RAYS_BUILD_S = 0.3     # the ray tracer's hierarchy of 1M triangles (the visibility issue)
VISIBILITY = ((0, "none"), (1, "sampled"), (2, "all samples"))  # the core's "visibility" values


# ----------------------------------------------------------------------------- the core

def core_render(scene, settings, repeat):
    from rsm_render import core
    times, runs = [], []
    for _ in range(repeat):
        t = time.perf_counter()
        result = core.render(scene, settings, outputs=["combined"])
        times.append(time.perf_counter() - t)
        runs.append(result["stats"])
    stats = dict(runs[-1])
    for key in [k for k in stats if k.startswith("time_")]:
        stats[key] = statistics.median(run[key] for run in runs)
        stats[key + "_min"] = min(run[key] for run in runs)
    stats["wall"] = statistics.median(times)
    return stats


def print_table(title, rows):
    print(f"\n{title}")
    print(f"{'':>16} " + " ".join(f"{h:>7}" for h in HEAD)
          + f" {'wall':>7} {'Msamples':>9} {'Mrays':>7}")
    for label, st in rows:
        print(f"{label:>16} " + " ".join(f"{st[k]:7.3f}" for k in STAGES)
              + f" {st['wall']:7.3f} {st['gather_samples'] / 1e6:9.1f}"
              + f" {st['visibility_rays'] / 1e6:7.2f}")


def cornell(triangles=None, lights=1):
    """The Cornell box with its spot light, its walls subdivided to about `triangles`."""
    import core_scenes as cs
    from rsm_render import core
    if triangles is None:
        sc = cs.cornell_box("spot")
    else:
        # 6 walls of 2 S^2 triangles (+ 24 for the boxes).
        s = max(1, int(round(math.sqrt(max(triangles - 24, 12) / 12.0))))
        sc = cs.cornell_box("spot", subdivide=s)
    if lights > 1:
        rows = [sc["lights"][0]]
        for i in range(1, lights):
            a = 2 * math.pi * i / lights
            rows.append(core.light_row(core.LIGHT_POINT, (40.0,) * 3,
                                       position=(0.6 * math.cos(a), 0.6 * math.sin(a), 1.6)))
        sc["lights"] = np.stack(rows)
    return sc


def core_sweeps(args):
    base = {"samples": 400, "map_size": 512}
    res_list = [(256, 256), (512, 512), (1280, 720), (1920, 1080)]
    tri_list = [1_000, 10_000, 100_000, 1_000_000]
    if args.quick:
        res_list, tri_list = res_list[:2], tri_list[:2]
    out = {}
    rows = []
    for w, h in res_list:
        rows.append((f"{w}x{h}", core_render(cornell(), dict(base, width=w, height=h), args.repeat)))
    print_table("Resolution (Cornell box, spot, 400 samples, 512^2 map), s:", rows)
    out["resolution"] = rows
    w, h = (512, 512) if args.quick else (1280, 720)
    rows = []
    for n in tri_list:
        sc = cornell(triangles=n)
        rows.append((f"{len(sc['triangles'])} tris",
                     core_render(sc, dict(base, width=w, height=h), args.repeat)))
    print_table(f"Triangles ({w}x{h}), s:", rows)
    rows = []
    for n in (1, 2, 4, 8):
        rows.append((f"{n} lights", core_render(cornell(lights=n), dict(base, width=w, height=h),
                                                args.repeat)))
    print_table(f"Lights ({w}x{h}; the others are point lights), s:", rows)
    rows = []
    for n in (16, 64, 256, 1024):
        rows.append((f"{n} samples", core_render(cornell(), dict(base, width=w, height=h, samples=n),
                                                 args.repeat)))
    print_table(f"Gather samples ({w}x{h}), s:", rows)
    rows = []
    for n in (1, 2):
        rows.append((f"{n} threads", core_render(cornell(), dict(base, width=w, height=h, threads=n),
                                                 args.repeat)))
    print_table(f"Threads ({w}x{h}), s:", rows)
    one, two = rows[0][1]["wall"], rows[1][1]["wall"]
    print(f"  speed-up with 2 threads: {one / two:.2f}x")
    return out


# ----------------------------------------------------------------------------- the gather

def memory_bandwidth():
    """Bytes per second of a large copy (read + write), one thread: numpy's memcpy."""
    a = np.ones(64 << 20, dtype=np.uint8)  # 64 MiB, far beyond the caches
    b = np.empty_like(a)
    best = float("inf")
    for _ in range(5):
        t = time.perf_counter()
        np.copyto(b, a)
        best = min(best, time.perf_counter() - t)
    return 2 * a.nbytes / best


def cpu_mhz():
    """The clock /proc/cpuinfo states (a virtual machine states the nominal one), or None."""
    try:
        with open("/proc/cpuinfo") as info:
            for line in info:
                if line.startswith("cpu MHz"):
                    return float(line.split(":")[1])
    except (OSError, ValueError):
        pass
    return None


def gather_rate(w, h, map_size, repeat, visibility=None):
    """Texel evaluations per second of the gather alone, and the threads: the sampled gather at
    every pixel (interpolation off, one camera sample) with 1024 samples against 16, the
    difference in evaluations over the difference in the time of that stage. `visibility`: the
    core's setting (None: its default, sampled)."""
    sc = cornell()
    runs = {}
    extra = {} if visibility is None else {"visibility": visibility}
    for n in (16, 1024):
        runs[n] = core_render(sc, dict({"width": w, "height": h, "aa_samples": 1, "samples": n,
                                        "interpolation": 0, "map_size": map_size}, **extra),
                              repeat)
    evals = runs[1024]["gather_samples"] - runs[16]["gather_samples"]
    seconds = runs[1024]["time_interp"] - runs[16]["time_interp"]
    return evals / seconds, runs[1024]["threads"]


def gather_throughput(args):
    """The gather's rate at the target's 512^2 map (4 MiB of compact texels, beyond the 2 MiB L2
    of a core) and at a 64^2 map (64 KiB, in L2), without visibility and with the default, against
    the limits of the machine."""
    w = h = 256 if args.quick else 512
    rate, threads = gather_rate(w, h, 512, args.repeat)
    small, _ = gather_rate(w, h, 64, args.repeat)
    bare, _ = gather_rate(w, h, 512, args.repeat, visibility=0)
    bare_small, _ = gather_rate(w, h, 64, args.repeat, visibility=0)
    bw = memory_bandwidth()
    # One evaluation reads one 16-byte compact texel (a quarter of a cache line, from anywhere
    # in the map around the receiver) as two 8-byte lanes of a gather, and does about 60
    # operations of arithmetic (where the sample lands and its weight, the position from the
    # depth, the octahedral normal, the half-precision flux, two dot products, d^2, reciprocal
    # estimates, three products), 16 to an AVX-512 instruction. A sample that lands off the map
    # reads nothing (about half of them on the Cornell box). A core issues at least 2 loads per
    # cycle, so with every load in L1 the loads allow clock texels per second a core: the
    # arithmetic, about 5 cycles an evaluation, bounds it, not the loads.
    bytes_per_eval, loads_per_eval = 16, 2
    mhz = cpu_mhz()
    print(f"\nGather ({w}x{h}, 1 camera sample, 1024 vs 16 samples, {threads} threads):")
    print(f"  512^2 map, visibility none: {bare / 1e9:.3f}e9 evaluations/s in all, "
          f"{bare / threads / 1e9:.3f}e9 per core (target {TARGET_GATHER_RATE / 1e9:.0f}e9 on both "
          f"cores); 64^2 map (in L2): {bare_small / 1e9:.3f}e9")
    # With the default visibility each gather also traces up to 32 rays (more distinct ones at
    # 1024 samples than at 16, whose draws fall on fewer samples), whose time is in the
    # difference too.
    print(f"  512^2 map, visibility sampled (the default): {rate / 1e9:.3f}e9 evaluations/s in "
          f"all, {rate / threads / 1e9:.3f}e9 per core; 64^2 map: {small / 1e9:.3f}e9")
    print(f"  memory bandwidth (copy, one thread): {bw / 1e9:.1f} GB/s -> at {bytes_per_eval} "
          f"bytes/evaluation at most {bw / bytes_per_eval / 1e9:.2f}e9 evaluations/s from DRAM")
    if mhz:
        bound = mhz * 1e6 * 2 / loads_per_eval * threads
        print(f"  load ports: {loads_per_eval} loads/evaluation, 2 per cycle at {mhz:.0f} MHz "
              f"-> at most {bound / 1e9:.2f}e9 evaluations/s on {threads} cores with every "
              f"load in L1")
    return {"rate": rate, "per_core": rate / threads, "rate_l2_map": small,
            "rate_no_visibility": bare, "rate_no_visibility_l2_map": bare_small, "bandwidth": bw,
            "mhz": mhz}


# ----------------------------------------------------------------------------- the rays

def ray_costs(args):
    """The ray tracer's build time (stats time_rays: Embree's hierarchy over every triangle,
    made when the visibility is on and a light's bounce is gathered) for the Cornell box
    subdivided to 100k and 1M triangles, at 256x256 so that little else runs; and the same
    256x256 Cornell box render with each visibility setting, back to back, with the ratios of
    its wall and gather+interp time to those of visibility none."""
    from rsm_render import core
    base = {"samples": 400, "map_size": 512, "width": 256, "height": 256}
    rows = []
    sc = cornell(triangles=100_000)
    rows.append((f"{len(sc['triangles'])} tris", core_render(sc, base, args.repeat)))
    sc = cornell(triangles=1_000_000)
    tris = len(sc["triangles"])
    one = core_render(sc, dict(base, threads=1), args.repeat)
    rows.append((f"{tris} tris", core_render(sc, base, args.repeat)))
    rows.append(("same, 1 thread", one))
    del sc
    print_table("Ray tracer build (Cornell box subdivided, 256x256, visibility sampled), s:",
                rows)
    st = rows[1][1]
    build = st["time_rays"]
    print(f"  hierarchy of {tris} triangles: {build:.3f} s (target {TARGET_RAYS_BUILD_S} s; "
          f"fastest of {args.repeat}: {st['time_rays_min']:.3f} s), {tris / build / 1e6:.1f}M "
          f"triangles/s on {st['threads']} threads; 1 thread {one['time_rays']:.3f} s "
          f"({one['time_rays'] / build:.2f}x)")
    sc = cornell()
    vis = []
    for value, name in VISIBILITY:
        vis.append((f"{value} {name}",
                    core_render(sc, dict(base, visibility=value), args.repeat)))
    rays = core.DEFAULT_SETTINGS.get("visibility_rays")
    print_table(f"Visibility (Cornell box, spot, 256x256, 400 samples, sampled = {rays} rays a "
                f"gather), s:", vis)
    none = vis[0][1]
    gather = lambda st: st["time_gather"] + st["time_interp"]  # noqa: E731
    for label, st in vis[1:]:
        print(f"  {label:>13} / none: wall {st['wall'] / none['wall']:.2f}x, gather+interp "
              f"{gather(st) / gather(none):.2f}x ({st['visibility_rays'] / 1e6:.2f}M rays, "
              f"build {st['time_rays'] * 1e3:.1f} ms)")
    return {"build": rows, "build_1m_s": build, "visibility": vis}


# ----------------------------------------------------------------------------- Blender

WORKER = r"""
import json, math, os, resource, sys, time
sys.path[:0] = [os.path.join(REPO, "addon"), os.path.join(REPO, "tests", "blender")]
import importlib
import bpy
import scenes
spec = json.loads(SPEC)
scenes.clear_scene(64)
info = getattr(importlib.import_module(spec.get("module", "scenes")), "build_" + spec["scene"])(64)
scene = bpy.context.scene
scene.render.resolution_x, scene.render.resolution_y = spec["res"]
if spec.get("extra_triangles"):
    # A subdivided grid standing in the room, as many triangles as asked for.
    n = int(math.sqrt(spec["extra_triangles"] / 2))
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=n, y_subdivisions=n, size=0.8,
                                    location=(-0.3, 0.3, 0.9), rotation=(1.2, 0.0, 0.4))
    bpy.context.active_object.data.materials.append(bpy.data.materials[0])
import render_scene
render_scene.setup_output(scene, os.path.join(spec["tmp"], "out.exr"))
out = {}
if spec["engine"] == "CYCLES":
    scene.render.engine = "CYCLES"
    render_scene.setup_cycles(scene, spec["bounces"], spec["samples"], 0)
else:
    render_scene.setup_rsm(scene, [f"{k}={v}" for k, v in spec.get("settings", {}).items()])
    from rsm_render import engine
bpy.ops.render.render()  # warm-up: the first render also loads kernels and fills caches
runs = []
for _ in range(spec["repeat"]):
    t = time.perf_counter()
    bpy.ops.render.render()
    runs.append((time.perf_counter() - t, dict(engine.last_timing) if spec["engine"] == "RSM"
                 else {}))
runs.sort(key=lambda r: r[0])
out["render_s"], timing = runs[len(runs) // 2]
if timing:  # the parts of that (the median) render, as the engine timed them
    out["export_s"], out["core_s"], out["handback_s"] = (timing["export"], timing["core"],
                                                         timing["handback"])
    out["triangles"], out["stats"] = timing["triangles"], timing["stats"]
def peak_rss():
    # VmHWM, the high-water mark of this process's own memory: getrusage's ru_maxrss is kept
    # across the exec that started this worker, so it would report at least the resident size
    # of the benchmark that spawned it.
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
out["peak_rss"] = peak_rss()
print("PERF=" + json.dumps(out))
"""


def blender_run(spec):
    import tempfile
    with tempfile.TemporaryDirectory() as tmp:
        spec = dict(spec, tmp=tmp)
        code = f"REPO = {REPO!r}\nSPEC = {json.dumps(spec)!r}\n" + WORKER
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              timeout=3600)
    for line in proc.stdout.splitlines():
        if line.startswith("PERF="):
            return json.loads(line[5:])
    raise RuntimeError(f"Blender worker failed ({spec['engine']}): {proc.stderr[-3000:]}")


def blender_targets(args):
    res = [1920, 1080]
    rsm = {"samples": 400, "map_size": 512}
    big = blender_run({"scene": "cornell_spot", "engine": "RSM", "res": res, "repeat": 3,
                       "settings": rsm, "extra_triangles": 300_000})
    print(f"\nIn Blender {'(pip bpy)'}: 1920x1080, one spot, 400 samples, 512^2 map, "
          f"{big['triangles']} triangles:")
    other = big['render_s'] - big['export_s'] - big['core_s'] - big['handback_s']
    print(f"  whole render {big['render_s']:.2f} s (target {TARGET_RENDER_S} s): export "
          f"{big['export_s']:.2f} s, core {big['core_s']:.2f} s, hand-back "
          f"{big['handback_s']:.2f} s, Blender's own work {other:.2f} s; peak memory "
          f"{big['peak_rss'] / 2**20:.0f} MiB")
    st = big["stats"]
    print("  core stages: " + ", ".join(f"{h} {st[k]:.2f} s" for k, h in zip(STAGES, HEAD)
                                         if k != "time_total"))
    huge = blender_run({"scene": "cornell_spot", "engine": "RSM", "res": [640, 360], "repeat": 1,
                        "settings": rsm, "extra_triangles": 1_000_000})
    print(f"  export of {huge['triangles']} triangles: {huge['export_s']:.2f} s (target "
          f"{TARGET_EXPORT_S} s); peak memory of that render (640x360): "
          f"{huge['peak_rss'] / 2**20:.0f} MiB (target {TARGET_PEAK_BYTES / 2**20:.0f} MiB)")
    return {"big": big, "huge": huge}


def cycles_ratio(args):
    """Cycles' time at 1920x1080 to reach the RSM default's error, over the RSM time there.

    Errors are measured at 256^2 against the 512-sample Cycles reference of the tests (whose own
    noise is subtracted in quadrature): Cycles' error falls as c / sqrt(spp) and RSM's is mostly
    bias, and neither depends on the resolution, so the spp Cycles needs at 256^2 is the spp it
    needs at 1920x1080. Cycles' time at 1920x1080 is measured at two sample counts and fitted
    as a + b spp."""
    import blender_harness as bh
    ref = bh.render_result("bpy", "cornell_spot", "CYCLES", 256, 1)
    ref_noise = 0.0124  # blender_harness.CYCLES_SAMPLES: cornell_spot, 1 bounce, 512 spp, 4.5
    rsm = bh.render_result("bpy", "cornell_spot", "RSM", 256)
    e_rsm = bh.rel_rmse(rsm.image, ref.image)
    points = []
    for spp in (16, 64):
        r = bh.render_result("bpy", "cornell_spot", "CYCLES", 256, 1, samples=spp, seed=7)
        e = math.sqrt(max(bh.rel_rmse(r.image, ref.image) ** 2 - ref_noise ** 2, 0.0))
        points.append((spp, e))
    c = statistics.mean(e * math.sqrt(spp) for spp, e in points)
    spp_needed = (c / e_rsm) ** 2
    timing = {}
    for spp in (4, 16):
        timing[spp] = blender_run({"scene": "cornell_spot", "engine": "CYCLES", "res": [1920, 1080],
                                   "repeat": 1, "bounces": 1, "samples": spp})["render_s"]
    b = (timing[16] - timing[4]) / 12.0
    a = timing[4] - 4 * b
    t_cycles = a + b * spp_needed
    t_rsm = blender_run({"scene": "cornell_spot", "engine": "RSM", "res": [1920, 1080],
                         "repeat": 3})["render_s"]
    print("\nCycles against RSM at 1920x1080 (Cornell box, spot, one bounce):")
    print(f"  RSM default: rel RMSE {e_rsm:.3f} against Cycles; Cycles' error "
          + ", ".join(f"{e:.3f} at {spp} spp" for spp, e in points)
          + f" -> {spp_needed:.0f} spp for RSM's error")
    print(f"  Cycles at 1920x1080: {timing[4]:.1f} s at 4 spp, {timing[16]:.1f} s at 16 spp -> "
          f"{t_cycles:.1f} s at {spp_needed:.0f} spp; RSM {t_rsm:.2f} s")
    print(f"  ratio {t_cycles / t_rsm:.1f}x (target {TARGET_CYCLES_RATIO:.0f}x)")
    return {"e_rsm": e_rsm, "spp_needed": spp_needed, "t_cycles": t_cycles, "t_rsm": t_rsm}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--quick", action="store_true",
                    help="the core's parts only, the sweeps at small sizes")
    parts = {"core": core_sweeps, "gather": gather_throughput, "rays": ray_costs,
             "blender": blender_targets, "cycles": cycles_ratio}
    ap.add_argument("--only", choices=list(parts), action="append",
                    help="run this part only (may be given more than once)")
    args = ap.parse_args()
    print(f"rsm-render perf, {os.cpu_count()} cores, {time.strftime('%Y-%m-%d %H:%M')}")
    for name, part in parts.items():
        if args.only and name not in args.only:
            continue
        if args.quick and not args.only and name in ("blender", "cycles"):
            continue
        part(args)
    print(f"\nthis process's peak memory: "
          f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB")


if __name__ == "__main__":
    main()
