"""Bad scenes in the RSM engine inside Blender: a clear error or a clean render, never a
crash (a crash of Blender loses the user's unsaved session).

Each case is one Blender process; render_scene.py exits with 2 and prints the engine's
error when the render failed, and a crash shows as a negative exit status (a signal).
"""

import math
import os
import re

import numpy as np
import pytest

import blender_harness as bh

pytestmark = pytest.mark.blender


def _run(blender, scene, res=64, **kwargs):
    # The memory limit turns a runaway allocation into a failure instead of a swap storm;
    # Blender itself needs well under 2 GB here.
    run = bh.run_render(blender, scene, "RSM", res=res, timeout=300, memory_limit_gb=12,
                        **kwargs)
    return run


def _cleanup(run):
    if os.path.exists(run.out):
        os.remove(run.out)


def _rendered_image(run):
    """The image of a render that must have succeeded (no crash, exit 0)."""
    try:
        assert not run.crashed, f"Blender crashed: {run.describe()}\n{run.output[-3000:]}"
        assert run.returncode == 0, f"{run.describe()}\n{run.output[-3000:]}"
        with np.load(run.out) as d:
            return d["image"]
    finally:
        _cleanup(run)


def _assert_refused(run, pattern):
    assert not run.crashed, f"Blender crashed: {run.describe()}\n{run.output[-3000:]}"
    assert run.returncode == 2, (
        f"expected the render to fail with an error: {run.describe()}\n{run.output[-3000:]}")
    assert re.search(pattern, run.message, re.IGNORECASE), (
        f"the error {run.message!r} does not say what is wrong (/{pattern}/)")


def test_no_camera(blender):
    run = _run(blender, "no_camera")
    _cleanup(run)
    bh.record(f"error_no_camera[{blender}]", returncode=run.returncode, wall_s=run.wall,
              message=run.message)
    _assert_refused(run, r"camera")


def test_nan_vertex(blender):
    run = _run(blender, "nan_vertex")
    _cleanup(run)
    bh.record(f"error_nan_vertex[{blender}]", returncode=run.returncode, wall_s=run.wall,
              message=run.message)
    _assert_refused(run, r"nan|finite")


def test_empty_mesh_renders(blender):
    run = _run(blender, "empty_mesh")
    image = _rendered_image(run)
    bh.record(f"empty_mesh[{blender}]", returncode=run.returncode, wall_s=run.wall,
              mean=float(image[..., :3].mean()))
    assert np.isfinite(image).all()
    assert image[..., :3].mean() > 0, "the plane beside the empty mesh did not render"


def test_huge_resolution_refused(blender):
    """100000 x 100000 asked: refused before allocating, quickly.

    Blender clamps resolution_x/y to 65536, so the engine sees 65536 x 65536 (69 GB of RGBA
    float for the image alone); the refusal is what is tested.
    """
    run = _run(blender, "plane_point", res=100000)
    _cleanup(run)
    bh.record(f"error_huge_resolution[{blender}]", returncode=run.returncode,
              wall_s=run.wall, max_rss_mb=run.max_rss_kb // 1024, message=run.message)
    # The message names the size the engine was given and the limit it exceeds: the camera
    # samples' 2^31 (hit first at 16 samples per pixel) or the memory it would need.
    _assert_refused(run, r"65536 x 65536 (pixels x 16 samples is more than 2\^31 camera samples"
                         r"|render .*needs about [0-9.]+ GiB)")
    assert "Unable to allocate" not in run.output, "it tried to allocate first"
    # Blender's start and the scene build are most of the time and memory (recorded as
    # error_huge_resolution in tests/out/figures.txt); the bounds are far above them, so that a
    # loaded machine does not fail the test, and far below what allocating the image would take.
    assert run.wall < 30.0, f"took {run.wall:.1f} s"
    assert run.max_rss_kb < 3 * 2**20, f"peak memory {run.max_rss_kb // 1024} MB"


def test_odd_file_renders_with_warnings(blender):
    """What real files hold renders, with a warning where it is drawn differently from Cycles:
    an empty, a curve without points, an empty text, an empty material slot, nodes without an
    output, an unknown shader, a zero-size area light and an instance scaled flat."""
    run = _run(blender, "odd_file")
    image = _rendered_image(run)
    bh.record(f"odd_file[{blender}]", returncode=run.returncode, wall_s=run.wall,
              mean=float(image[..., :3].mean()))
    assert np.isfinite(image).all()
    assert image[..., :3].mean() > 0, "the plane did not render"
    for pattern in (r"Warning: Object 'EmptySlot': material slot 1 is empty",
                    r"Warning: Material 'NoOutput' has no Material Output",
                    r"Warning: Material 'Toon': shader .* is not supported",
                    r"'ZeroSizeArea': area light of zero size"):
        assert re.search(pattern, run.output), f"no report matching /{pattern}/"


def test_nan_in_a_setting_is_refused(blender):
    """NaN reaching a setting (a driver, a script) is refused with the setting's name."""
    run = _run(blender, "plane_point", settings={"radius": "nan"})
    _cleanup(run)
    bh.record(f"error_nan_setting[{blender}]", returncode=run.returncode, wall_s=run.wall,
              message=run.message)
    _assert_refused(run, r"radius.*nan")


def test_render_beyond_available_memory_refused(blender):
    """A render whose estimate exceeds what the machine can still give fails before it starts,
    with how much it needs and what to lower, and Blender lives on: no address-space limit here,
    so without the refusal Linux would let it allocate until the out-of-memory killer ends it.

    The size is chosen from what this machine can give now: 16 samples per pixel at a square
    resolution that needs about 1.5 times that (under the core's 2^31 camera samples), with
    8192^2 light maps added where the camera's buffers alone cannot get there.
    """
    from rsm_render import core

    available = core.available_memory()
    assert available > 0, "the core cannot tell how much memory this machine has"
    want = 1.5 * available
    per_pixel = 16 * 16 + 96  # the core's estimate at 16 samples per pixel, bytes
    side = min(int(math.ceil(math.sqrt(want / per_pixel))), int(math.sqrt(2**31 / 16)) - 1)
    settings = {"aa_samples": 16}
    if side * side * per_pixel < want:
        settings.update(shadow_map_size=8192, map_size=8192)  # a point light: 6 faces of each
        if side * side * per_pixel + 6 * 8192**2 * 40 < want:
            pytest.skip(f"{available / 2**30:.0f} GiB available: more than a render under "
                        "2^31 samples and 8192^2 maps needs")
    run = bh.run_render(blender, "plane_point", "RSM", res=side, timeout=300, settings=settings)
    _cleanup(run)
    bh.record(f"error_beyond_available_memory[{blender}]", returncode=run.returncode,
              wall_s=run.wall, max_rss_mb=run.max_rss_kb // 1024, res=side,
              available_gib=round(available / 2**30, 2), message=run.message)
    _assert_refused(run, r"needs about [\d.]+ GiB .*more than the [\d.]+ GiB .*lower the "
                         r"resolution, the samples per pixel or the map sizes")
    # Refused before anything large was allocated: Blender's own start and the scene build.
    assert run.max_rss_kb < 3 * 2**20, f"peak memory {run.max_rss_kb // 1024} MB"
    assert run.wall < 60.0, f"took {run.wall:.1f} s"
