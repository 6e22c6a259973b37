"""The addon's panels and settings in both Blenders, headless (tests/blender/ui_check.py).

Blender draws no panel without a window, so the check calls each panel's draw with a stub
layout that holds every call to Blender's own UILayout RNA (functions, keywords, enum values,
the properties ``prop`` names), for every light type, with and without material and world
nodes; it also applies each quality preset and checks the per-light and thread settings reach
the core.
"""

import os
import subprocess

import pytest

import blender_harness as bh

pytestmark = pytest.mark.blender

SCRIPT = os.path.join(bh.TESTS, "blender", "ui_check.py")


def test_panels_draw_and_settings_apply(blender):
    run = subprocess.run(bh.script_command(blender, SCRIPT), capture_output=True, text=True,
                         cwd=bh.REPO, timeout=300)
    output = run.stdout + run.stderr
    failures = [line for line in output.splitlines() if line.startswith("FAIL:")]
    assert run.returncode == 0 and "UI CHECK OK" in run.stdout, (
        f"exit {run.returncode}; " + ("\n".join(failures) or output[-4000:]))
    bh.record(f"ui_check[{blender}]", result=run.stdout.strip().splitlines()[-1])
