"""Fixtures for the Blender tests: which Blender, and renders cached for the session.

Both Blenders are required (the README installs both): a missing one fails its tests, it
does not skip them. Cycles references are rendered once per session (and kept on disk in
tests/.cache between sessions); RSM renders are kept in memory for the session, so a test
that needs the same RSM image as another does not render it again.
"""

import os
import sys

import pytest

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import blender_harness as bh  # noqa: E402

# The add-on's pytest plugin: the rsm_compare fixture (tests/test_compare.py uses it).
pytest_plugins = ("rsm_render.testing",)

BLENDER_IDS = bh.BLENDER_IDS
HOW = {"bpy": "pip install bpy==4.5.* into the test venv (Python 3.11)",
       "blender3": "apt-get install blender (Debian 12: Blender 3.4)"}


@pytest.fixture(scope="session", params=list(BLENDER_IDS), ids=list(BLENDER_IDS.values()))
def blender(request):
    """The name of a Blender in blender_harness.BLENDERS: 'bpy' or 'blender3'."""
    name = request.param
    if name not in bh.BLENDERS:
        pytest.fail(f"{BLENDER_IDS[name]} is not available ({HOW[name]}); found "
                    f"{sorted(bh.BLENDERS)}", pytrace=False)
    return name


@pytest.fixture(scope="session")
def cycles_reference():
    """cycles_reference(blender, scene, bounces, res=RES) -> blender_harness.Result, cached."""
    def get(blender, scene, bounces=0, res=bh.RES):
        return bh.render_result(blender, scene, "CYCLES", res, bounces)
    return get


@pytest.fixture(scope="session")
def rsm():
    """rsm(blender, scene, regions=False, res=RES, **settings) -> blender_harness.Result,
    cached for the session (the engine does not change during a run)."""
    cache = {}

    def get(blender, scene, regions=False, res=bh.RES, **settings):
        key = (blender, scene, regions, res, tuple(sorted(settings.items())))
        if key not in cache:
            cache[key] = bh.render_result(blender, scene, "RSM", res, settings=settings,
                                          regions=regions)
        return cache[key]
    return get


def pytest_sessionstart(session):
    """The list of references this run uses starts empty (blender_harness.USED_LIST)."""
    if os.path.exists(bh.USED_LIST):
        os.remove(bh.USED_LIST)


def pytest_sessionfinish(session, exitstatus):
    """With RSM_RECORD_FIGURES=1: write what the tests measured into tests/figures.json and
    regenerate README.md's figures block (tools/figures.py)."""
    import figure_table  # noqa: PLC0415
    if not figure_table.RECORD:
        return
    def version_of(blender_id):
        names = {v: k for k, v in bh.BLENDER_IDS.items()}
        return bh.blender_version(names[blender_id]) if blender_id in names else "core"
    changes = figure_table.write_recorded(version_of)
    for case, metric, blender_id, old, new in changes:
        was = "new" if old is None else f"{old:.5g}"
        print(f"\nrecorded {case} {metric} [{blender_id}]: {was} -> {new:.5g}", end="")
    sys.path.insert(0, os.path.join(bh.REPO, "tools"))
    import figures  # noqa: PLC0415
    figures.write_readme()
    print(f"\n{len(changes)} figures written to {figure_table.TABLE}; README.md regenerated")
