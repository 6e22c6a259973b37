"""Time of a render with the render plan against the same render with every effect forced on.

    .venv/bin/python bench/plan_vs_forced.py [--res 256] [--repeat 5]

The scene is the Cornell box with seven lights of which four cannot change the image (no power,
black, pointing away, too faint to bounce); see tests/core_scenes.many_lights_room. Both
settings run alternately in one process, and the medians and their ratio are printed with the
work counters that explain it.
"""

import argparse
import os
import statistics
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:0] = [os.path.join(HERE, "..", "addon"), os.path.join(HERE, "..", "tests")]

from rsm_render import core  # noqa: E402
import core_scenes  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--res", type=int, default=256)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    scene = core_scenes.many_lights_room()
    settings = {"width": args.res, "height": args.res}
    runs = {"plan": [], "forced": []}
    stats = {}
    for _ in range(args.repeat):
        for name, extra in (("plan", {}), ("forced", {"force_all": 1})):
            t = time.perf_counter()
            r = core.render(scene, dict(settings, **extra), outputs=["combined"])
            runs[name].append(time.perf_counter() - t)
            stats[name] = r["stats"]
    print(f"{len(scene['lights'])} lights, {args.res}x{args.res}, median of {args.repeat}:")
    print(f"{'':8} {'time s':>8} {'faces':>6} {'gather samples':>15}")
    for name in ("plan", "forced"):
        st = stats[name]
        print(f"{name:8} {statistics.median(runs[name]):8.3f} {st['faces_rendered']:6d} "
              f"{st['gather_samples']:15d}")
    ratio = statistics.median(runs["forced"]) / statistics.median(runs["plan"])
    print(f"forced / plan time: {ratio:.2f}x")


if __name__ == "__main__":
    main()
