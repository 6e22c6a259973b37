"""What a light hidden above a closed ceiling costs: the Cornell box alone against the box with
a spot above its ceiling, side by side in one run.

    .venv/bin/python bench/occluded_light.py [--res 256] [--repeat 7] [--bounces 1]

The render plan proves from the triangles that the spot reaches nothing the camera sees and
that the room is closed on every side (csrc/rsm_occluders.h), and gives it no shadow map, RSM or
gather. The rows take turns in one process: the box, the box with the spot, and both again with
force_all (every light's maps and gather made, what the spot cost before the plan could prove
it hidden). Prints the medians of the wall and the CPU time (all threads) of each, their ratios
to the box alone, and whether the two planned renders have the same pixels in every plane.
"""

import argparse
import os
import statistics
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:0] = [os.path.join(HERE, "..", "addon"), os.path.join(HERE, "..", "tests")]

from rsm_render import core  # noqa: E402
import core_scenes  # noqa: E402

PLANES = ["combined", "direct", "indirect", "emission", "albedo", "normal", "depth", "shadow"]


def spot_above_ceiling():
    return core.light_row(core.LIGHT_SPOT, (300.0,) * 3, position=(0.0, 0.0, 2.5),
                          spot_size=np.radians(100.0), spot_blend=0.2, radius=0.0)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--res", type=int, default=256)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--bounces", type=int, default=1)
    args = ap.parse_args()
    box = core_scenes.cornell_box()
    both = core_scenes.with_lights(box, spot_above_ceiling())
    settings = {"width": args.res, "height": args.res, "bounces": args.bounces}
    rows = {"box": (box, {}), "box + spot": (both, {}),
            "box, forced": (box, {"force_all": 1}), "box + spot, forced": (both, {"force_all": 1})}
    wall = {k: [] for k in rows}
    cpu = {k: [] for k in rows}
    last = {}
    for _ in range(args.repeat):
        for name, (sc, extra) in rows.items():
            t, c = time.perf_counter(), time.process_time()
            last[name] = core.render(sc, dict(settings, **extra), outputs=PLANES)
            wall[name].append(time.perf_counter() - t)
            cpu[name].append(time.process_time() - c)
    print(f"Cornell box, {args.res}x{args.res}, bounces {args.bounces}, median of {args.repeat}:")
    print(f"{'':20} {'wall s':>8} {'CPU s':>8} {'faces':>6} {'gather samples':>15}   "
          "ratio to its box (wall, CPU)")
    for name in rows:
        base = "box, forced" if "forced" in name else "box"
        w, c = statistics.median(wall[name]), statistics.median(cpu[name])
        st = last[name]["stats"]
        print(f"{name:20} {w:8.3f} {c:8.3f} {st['faces_rendered']:6d} {st['gather_samples']:15d}"
              f"   {w / statistics.median(wall[base]):.3f}x {c / statistics.median(cpu[base]):.3f}x")
    print("the spot's plan:", last["box + spot"]["plan"][1]["reason"])
    a, b = last["box"], last["box + spot"]
    same = all(np.array_equal(a[k], b[k]) for k in PLANES)
    print("box + spot has the box's pixels in every plane:", same)


if __name__ == "__main__":
    main()
