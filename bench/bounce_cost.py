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
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import versus_commit  # noqa: E402

ADDON = os.path.join(os.path.dirname(HERE), "addon")
SETTINGS = {"one bounce": {"bounces": 1}, "default": {}}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    versus_commit.add_run_arguments(p)
    args = p.parse_args(argv)
    scenes = args.scene or ["cornell_spot", "sun_room"]
    got, ran = versus_commit.take_turns({k: (ADDON, v) for k, v in SETTINGS.items()}, scenes,
                                        args.rounds, args.renders)
    print(f"\n256 x 256, Blender 4.5: {args.rounds} rounds x {args.renders} renders per "
          "setting and scene")
    print(f"{'scene':14s} {'setting':12s} {'wall median':>12s} {'wall least':>11s} "
          f"{'CPU median':>11s}   ratios to one bounce (wall median, least, CPU)   bounces")
    for s in scenes:
        base = versus_commit.summary(got[("one bounce", s)])
        for k in SETTINGS:
            bounces, why = ran[(k, s)] or (None, None)
            print(versus_commit.row(s, k, versus_commit.summary(got[(k, s)]), base)
                  + f"   {bounces}: {why}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
