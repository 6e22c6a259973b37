"""render_scene.py for the scenes of relief_scenes.py: the same arguments, output and exit
statuses (see render_scene.py), the scene taken from relief_scenes.BUILDERS.

A script of its own, as render_world_scene.py is, so that the scripts whose hashes key the
other cached Cycles references stay as they are.
"""

import os
import sys
import traceback

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import relief_scenes  # noqa: E402  (needs the path above)
import render_scene  # noqa: E402

# Transparent surfaces are passed through as Cycles' defaults do (8 of them; render_scene.py
# allows none, where no scene of its own has any): a bounce limit of 0 stops a ray at an alpha
# card, which would then show black where it is clear.
TRANSPARENT_BOUNCES = 8
_setup_cycles = render_scene.setup_cycles


def setup_cycles(scene, bounces, samples, seed):
    _setup_cycles(scene, bounces, samples, seed)
    scene.cycles.transparent_max_bounces = TRANSPARENT_BOUNCES


if __name__ == "__main__":
    render_scene.scenes = relief_scenes  # parse_args and main read scenes.BUILDERS
    render_scene.setup_cycles = setup_cycles
    try:
        render_scene.main()
    except SystemExit as exit_:  # argparse
        render_scene._exit(4 if exit_.code else 0)
    except BaseException:
        traceback.print_exc()
        render_scene._fail("exception in render_relief_scene.py", 3)
