"""The cost of the further bounces: the default render against the one-bounce render, side by
side in one run.

    .venv/bin/python bench/bounce_cost.py                       # Cornell box and sun room
    .venv/bin/python bench/bounce_cost.py --rounds 5 --scene cornell_spot

Renders each test scene (tests/blender/scenes.py) at 256 x 256 in Blender 4.5 (the pip bpy)
with the add-on's default settings, and with Bounces set to 1, from export to pixels as
bpy.ops.render.render takes it (bench/versus_commit.py's renderer: one Blender process per
setting and scene and round, one warm-up render, then --renders timed; the settings take
turns). Prints per scene and setting the median and least wall time, the median CPU time, the
ratios to the one-bounce render, and how many bounces the plan ran and why.
"""

import argparse
import os
import statistics
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import versus_commit  # noqa: E402

ADDON = os.path.join(os.path.dirname(HERE), "addon")
SETTINGS = {"one bounce": {"bounces": 1}, "default": {}}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scene", action="append", help="of tests/blender/scenes.py (default: "
                   "cornell_spot and sun_room)")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--renders", type=int, default=5, help="timed renders per process")
    args = p.parse_args(argv)
    scenes = args.scene or ["cornell_spot", "sun_room"]
    got = {(k, s): [] for k in SETTINGS for s in scenes}
    ran = {}
    for r in range(args.rounds):
        for s in scenes:
            for k, settings in SETTINGS.items():
                t, ran[(k, s)] = versus_commit.renders_of(ADDON, s, args.renders, settings)
                got[(k, s)] += t
        print(f"round {r + 1} of {args.rounds} done", flush=True)
    print(f"\n256 x 256, Blender 4.5: {args.rounds} rounds x {args.renders} renders per "
          "setting and scene")
    print(f"{'scene':14s} {'setting':11s} {'wall median':>12s} {'wall least':>11s} "
          f"{'CPU median':>11s}   ratios to one bounce (wall median, least, CPU)   bounces")
    for s in scenes:
        rows = {}
        for k in SETTINGS:
            v = got[(k, s)]
            rows[k] = (statistics.median(w for w, _ in v), min(w for w, _ in v),
                       statistics.median(c for _, c in v))
        for k, m in rows.items():
            bounces, why = ran[(k, s)] or (None, None)
            print(f"{s:14s} {k:11s} {m[0]:11.3f}s {m[1]:10.3f}s {m[2]:10.3f}s   "
                  + ", ".join(f"{x / y:.2f}x" for x, y in zip(m, rows["one bounce"]))
                  + f"   {bounces}: {why}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
