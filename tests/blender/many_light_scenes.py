"""Test scenes lit by many point lights (issue 19), built with bpy alone (Blender 3.4 and
4.5, factory startup): the Cornell room of scenes.py with its lights where
tests/many_light_layout.py puts them.

Kept apart from scenes.py, as world_scenes.py is: the Cycles references are cached under a
hash of the file that builds their scene. Each ``build_<name>(resolution)`` returns an
``info`` dict as scenes.py's builders do.
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import scenes  # noqa: E402
from many_light_layout import light_positions  # noqa: E402


def many_lights(n, total):
    """n equal point lights of `total` W in all, without radius (hard shadows)."""
    for p in light_positions(n):
        scenes.light("POINT", p, energy=total / n, radius=0.0)


def build_cornell_many_400(resolution):
    """The Cornell room lit only by 400 point lights of 0.02 W (8 W in all) over its boxes."""
    info = scenes._cornell(resolution)
    many_lights(400, 8.0)
    return dict(info, lights=400, total_w=8.0)


def build_cornell_many_4000(resolution):
    """The Cornell room lit by 4000 point lights of 2 mW (8 W in all)."""
    info = scenes._cornell(resolution)
    many_lights(4000, 8.0)
    return dict(info, lights=4000, total_w=8.0)


BUILDERS = {name[len("build_"):]: fn for name, fn in globals().items()
            if name.startswith("build_")}
