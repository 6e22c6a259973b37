"""render_scene.py for the scenes of many_light_scenes.py: the same arguments, output and exit
statuses (see render_scene.py), the scene taken from many_light_scenes.BUILDERS.

A script of its own so that render_scene.py and scenes.py, whose hashes key the cached Cycles
references of their scenes, stay as they are.
"""

import os
import sys
import traceback

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import render_scene  # noqa: E402  (needs the path above)
import many_light_scenes  # noqa: E402

if __name__ == "__main__":
    render_scene.scenes = many_light_scenes  # parse_args and main read scenes.BUILDERS
    try:
        render_scene.main()
    except SystemExit as exit_:  # argparse
        render_scene._exit(4 if exit_.code else 0)
    except BaseException:
        traceback.print_exc()
        render_scene._fail("exception in render_many_light_scene.py", 3)
