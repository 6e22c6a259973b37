"""The Sky Texture's cost: the time the core takes to compute the Nishita and Preetham skies'
maps at three sizes, and the time of a render lit by the Nishita sky (with its sun, and
without) against the same render under a constant world of the sky's mean radiance.

    .venv/bin/python bench/sky_cost.py [--res 256] [--repeat 3]

The scene is a 10 m floor with two boxes on it seen from 4 m (tests/core_scenes.SceneBuilder),
direct light and one bounce, the add-on's map size (export.SKY_MAP_SIZE, 1024 x 512); the sky
is sky_scenes.py's (sun 30 degrees up, default densities, strength 0.05). The variants run in
turns in one process, and the medians of their wall times on all cores (the core's own
stats.time_total) and CPU times (all threads) and their ratios are printed.
"""

import argparse
import math
import os
import statistics
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:0] = [os.path.join(HERE, "..", "addon"), os.path.join(HERE, "..", "tests")]

from rsm_render import core  # noqa: E402
import core_scenes as cs  # noqa: E402

SKY = dict(sun_elevation=math.radians(30.0), sun_rotation=math.radians(120.0),
           sun_size=math.radians(0.545), sun_intensity=1.0, altitude=0.0, air_density=1.0,
           dust_density=1.0, ozone_density=1.0, sun_disc=True)
STRENGTH = 0.05
MAP_SIZE = (1024, 512)  # export.SKY_MAP_SIZE (export.py needs bpy)


def mean_radiance(pixels):
    """The map's mean radiance over the sphere (texels weighted by their solid angle)."""
    h = pixels.shape[0]
    w = np.cos(((np.arange(h) + 0.5) / h - 0.5) * math.pi)[:, None, None]
    return (pixels * w).sum(axis=(0, 1)) / (w.sum() * pixels.shape[1])


def scene():
    b = cs.SceneBuilder()
    white, orange = b.material((0.8, 0.8, 0.8)), b.material((0.8, 0.45, 0.15))
    b.quad((-5, -5, 0), (10, 0, 0), (0, 10, 0), white)
    b.box((-0.6, -0.4, 0.0), (0.2, 0.4, 0.9), orange)
    b.box((0.5, 0.3, 0.0), (1.1, 0.9, 0.5), white)
    return b.scene(cs.perspective((3.0, -4.6, 1.7), (0.0, 0.2, 0.5), 50.0))


def timed(fn, repeat):
    """Medians of the wall and the CPU time (all threads) of fn: on a shared machine the CPU
    time is the steadier."""
    wall, cpu = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return statistics.median(wall), statistics.median(cpu)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--res", type=int, default=256)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    for w in (512, 1024, 2048):
        t = timed(lambda: core.sky_map(SKY, w, w // 2), args.repeat)
        tp = timed(lambda: core.sky_preetham_map((0.75, -0.43, 0.5), 3.0, w, w // 2),
                   args.repeat)
        print(f"map {w} x {w // 2}: Nishita {t[0]:.3f} s wall ({t[1]:.3f} s CPU), "
              f"Preetham {tp[0]:.3f} s wall ({tp[1]:.3f} s CPU)", flush=True)
    sun_map, _ = core.sky_map(SKY, *MAP_SIZE)
    sky_map, _ = core.sky_map(dict(SKY, sun_disc=False), *MAP_SIZE)
    base = scene()
    variants = {}
    for name, pixels in (("sky with sun", sun_map), ("sky, no sun", sky_map)):
        mean = tuple(float(c) * STRENGTH for c in mean_radiance(pixels))
        variants[name] = dict(base, background=(STRENGTH,) * 3, world=(STRENGTH,) * 3,
                              world_map=pixels, world_map_rotation=np.eye(3))
        variants[f"constant = mean of {name}"] = dict(base, background=mean, world=mean)
    settings = {"width": args.res, "height": args.res}
    times = {name: [] for name in variants}
    for _ in range(args.repeat):
        for name, sc in variants.items():
            c0 = time.process_time()
            result = core.render(sc, settings, outputs=["combined"])
            times[name].append((result["stats"]["time_total"], time.process_time() - c0))
    medians = {name: tuple(statistics.median(x) for x in zip(*t)) for name, t in times.items()}
    for name, (wall, cpu) in medians.items():
        other = (f"constant = mean of {name}" if not name.startswith("constant") else None)
        ratio = (f"  {wall / medians[other][0]:.2f} x its constant world's wall, "
                 f"{cpu / medians[other][1]:.2f} x its CPU" if other else "")
        print(f"{name:32s} median {wall:.3f} s wall, {cpu:.3f} s CPU{ratio}", flush=True)


if __name__ == "__main__":
    main()
