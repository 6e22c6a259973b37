"""The core's memory limit is what the machine can still give, and its estimate is an upper
bound of what a render takes, close enough to refuse only what would not fit."""

import os
import re
import subprocess
import sys
import textwrap

import pytest

from rsm_render import core


def _meminfo_available():
    with open("/proc/meminfo") as f:
        for line in f:
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    pytest.fail("no MemAvailable in /proc/meminfo")


def test_available_memory_is_what_is_left_less_a_margin():
    before = _meminfo_available()
    available = core.available_memory()
    after = _meminfo_available()
    assert available > 0
    # At most MemAvailable less an eighth (a cgroup limit can only lower it).
    assert available <= max(before, after) * 7 / 8 + 2**20
    assert available <= max(before, after) - 256 * 2**20 + 2**20


# Renders measured in a fresh interpreter: the growth of its peak RSS over its resident memory
# just before the render (the scene arrays already built) against the core's estimate, read from the refusal of
# the same render with a 1-byte limit; one render dominated by the camera's samples, one by the
# light maps and the triangles.
_MEASURE = textwrap.dedent("""
    import resource, sys
    import numpy as np
    import core_scenes as cs
    from rsm_render import core
    w, h, spp, sub, sm, rm = map(int, sys.argv[1:7])
    sc = cs.cornell_box("point", subdivide=sub)
    sc["lights"] = np.stack([sc["lights"][0], core.light_row(
        core.LIGHT_SPOT, (100.0,) * 3, position=(0.2, 0.3, 1.9), spot_size=2.5)])
    scene = core.pack_scene(sc) | {"camera": sc["camera"]}
    s = dict(width=w, height=h, aa_samples=spp, shadow_map_size=sm, map_size=rm, samples=16)
    planes = {"combined": np.zeros((h, w, 4), np.float32)}
    try:
        core._core.render(core.pack_scene(scene), dict(core.DEFAULT_SETTINGS, **s,
                          memory_limit=1.0), planes, None)
    except MemoryError as e:
        print("ESTIMATE", e)
    del planes
    with open("/proc/self/statm") as f:  # resident now (the peak so far may be higher)
        base = int(f.read().split()[1]) * resource.getpagesize()
    core.render(scene, s)
    # The peak of this process's own memory (VmHWM starts anew at exec; ru_maxrss would carry
    # the peak of the pytest process that forked it).
    with open("/proc/self/status") as f:
        peak = next(int(line.split()[1]) * 1024 for line in f if line.startswith("VmHWM:"))
    print("GROWTH", peak - base)
""")


@pytest.mark.parametrize("args", [(1920, 1080, 16, 10, 1024, 256), (640, 360, 4, 200, 4096, 1024)],
                         ids=["camera", "maps"])
def test_estimate_bounds_the_measured_peak(args):
    tests = os.path.dirname(os.path.abspath(__file__))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [os.path.join(os.path.dirname(tests), "addon"), tests]))
    out = subprocess.run([sys.executable, "-c", _MEASURE, *map(str, args)], capture_output=True,
                         text=True, check=True, env=env).stdout
    estimate = float(re.search(r"needs about ([\d.]+) GiB", out).group(1)) * 2**30
    growth = int(re.search(r"GROWTH (\d+)", out).group(1))
    assert estimate >= growth, f"estimated {estimate / 2**30:.2f} GiB, took {growth / 2**30:.2f}"
    assert estimate <= 2.0 * growth, (
        f"estimated {estimate / 2**30:.2f} GiB for {growth / 2**30:.2f}: too loose, it would "
        "refuse renders that fit")
