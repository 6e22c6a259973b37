"""render_scene.py for the scenes of program_scenes.py: the same arguments, output and exit
statuses (see render_scene.py), the scene taken from program_scenes.BUILDERS.

A script of its own, as render_world_scene.py is, so that the scripts whose hashes key the
other cached Cycles references stay as they are.
"""

import os
import sys
import traceback

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import program_scenes  # noqa: E402  (needs the path above)
import render_relief_scene  # noqa: E402  (Cycles' set-up for alpha: transparent bounces)
import render_scene  # noqa: E402

if __name__ == "__main__":
    render_scene.scenes = program_scenes  # parse_args and main read scenes.BUILDERS
    # The relief variant's alpha card is seen through as Cycles' defaults do.
    render_scene.setup_cycles = render_relief_scene.setup_cycles
    try:
        render_scene.main()
    except SystemExit as exit_:  # argparse
        render_scene._exit(4 if exit_.code else 0)
    except BaseException:
        traceback.print_exc()
        render_scene._fail("exception in render_program_scene.py", 3)
