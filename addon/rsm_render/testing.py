"""A pytest plugin: "RSM stays within X % of Cycles on these shots", with the report on failure.

Load it with ``pytest -p rsm_render.testing``, ``pytest_plugins = ["rsm_render.testing"]`` in
the rootdir's conftest.py, or by installing the add-on as a package (its pytest11 entry
point). Then, in a test::

    def test_shot_010(rsm_compare):
        shot = rsm_compare("shots/010.blend", frame=12, bounces=1)
        shot.check(rel_rmse=0.08, bias=0.02, fail_share=0.10, indirect_rel_rmse=0.5)

``rsm_compare`` runs the comparison command (compare.py) on the file in a Blender subprocess
and returns a Comparison: its ``figures`` (as in report.json), ``times`` and ``report`` (the
page's path). ``check`` fails the test when a figure is over its limit, with a message that
names each figure, its limit and the report. Cycles references are cached by the file's
content and the settings (``--rsm-compare-cache``), so a rerun renders only RSM.

Options: ``--rsm-blender`` (the Blender that renders: a Python with the bpy module or the
Blender program; default this Python if it imports bpy, else ``blender`` on PATH),
``--rsm-compare-cache`` (default as compare.py's) and ``--rsm-report-dir`` (default each
test's tmp_path).

Nothing here imports bpy: the tests' Python need not be Blender's.
"""

import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys

import pytest

PACKAGE_DIR = os.path.dirname(os.path.abspath(__file__))
COMPARE_SCRIPT = os.path.join(PACKAGE_DIR, "compare.py")

# check()'s limits: a figure name, optionally after the comparison it belongs to; the bias is
# limited in size (either sign).
PARTS = ("direct", "indirect", "cycles_oidn")
FIGURES = ("rel_rmse", "bias", "flip", "fail_share")


class CompareFailed(Exception):
    """The comparison command gave no report; the message has its output's end."""


def default_blender():
    """This Python if it has the bpy module, else the Blender program on PATH, else None."""
    if importlib.util.find_spec("bpy") is not None:
        return sys.executable
    return shutil.which("blender")


def command(blender, blend, options):
    """The command line that compares ``blend`` in ``blender`` (a Python with bpy, or a Blender
    program: told apart by 'blender' in the executable's name)."""
    if "blender" in os.path.basename(blender).lower():
        return [blender, "-b", "--factory-startup", os.path.abspath(blend), "--python",
                COMPARE_SCRIPT, "--", *options]
    return [blender, "-m", "rsm_render.compare", os.path.abspath(blend), *options]


def compare(blend, out, frame=None, samples=None, bounces=None, converged=False, noise=None,
            max_samples=None, denoise=False, cache=None, blender=None, timeout=3600):
    """Run the comparison command on a .blend into the folder ``out``; return its Comparison.
    The options are the command's (python -m rsm_render.compare --help). Raises CompareFailed
    when it wrote no report."""
    blender = blender or default_blender()
    if not blender:
        raise CompareFailed("no Blender: install the bpy module (pip install bpy) or the "
                            "Blender program, or give --rsm-blender")
    options = ["-o", os.path.abspath(out)]
    for name, value in (("--frame", frame), ("--samples", samples), ("--bounces", bounces),
                        ("--noise", noise), ("--max-samples", max_samples), ("--cache", cache)):
        if value is not None:
            options += [name, str(value)]
    options += (["--converged"] if converged else []) + (["--denoise"] if denoise else [])
    cmd = command(blender, blend, options)
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [os.path.dirname(PACKAGE_DIR)] + [p for p in [env.get("PYTHONPATH")] if p])
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
    path = os.path.join(out, "report.json")
    if run.returncode != 0 or not os.path.exists(path):
        tail = (run.stdout + run.stderr)[-4000:]
        raise CompareFailed(f"{' '.join(cmd)} exited with {run.returncode}:\n{tail}")
    with open(path) as f:
        return Comparison(json.load(f), run.stdout + run.stderr)


class Comparison:
    """One comparison's report.json: figures {'image'|'direct'|'indirect'|'cycles_oidn':
    {'rel_rmse', 'bias', 'flip', 'fail_share', ...}}, times {'rsm', 'cycles', 'ratio', ...},
    report (the page), and the rest as ``data``."""

    def __init__(self, data, output=""):
        self.data = data
        self.figures = data["figures"]
        self.times = data["times"]
        self.report = data["report"]
        self.output = output

    def failures(self, **limits):
        """Messages of the figures over their limits ([] when all are within). Limits are
        named FIGURE (the image) or PART_FIGURE (PART among direct, indirect, cycles_oidn):
        rel_rmse=0.05, indirect_rel_rmse=0.3, bias=0.02 (its size), ..."""
        messages = []
        for name, limit in limits.items():
            part, figure = "image", name
            for prefix in PARTS:
                if name.startswith(prefix + "_"):
                    part, figure = prefix, name[len(prefix) + 1:]
            if figure not in FIGURES:
                raise TypeError(f"check(): no figure {name!r}; figures are "
                                f"{', '.join(FIGURES)}, optionally after one of "
                                f"{', '.join(p + '_' for p in PARTS)}")
            if part not in self.figures:
                messages.append(f"{name}: the report has no {part} comparison")
                continue
            value = self.figures[part][figure]
            if value is None:
                messages.append(f"{name}: not measured (see the report)")
                continue
            size = abs(value) if figure == "bias" else value
            if size > limit:
                messages.append(f"{name} = {value:.4g}, over the limit {limit:.4g}")
        return messages

    def check(self, **limits):
        """Fail the test (pytest.fail) when a figure is over its limit; the message names the
        report."""
        messages = self.failures(**limits)
        if messages:
            pytest.fail(f"RSM against Cycles on {self.data['blend']} (frame "
                        f"{self.data['frame']}): " + "; ".join(messages)
                        + f"\nreport: {self.report}", pytrace=False)


def pytest_addoption(parser):
    group = parser.getgroup("rsm_render", "RSM against Cycles (rsm_render.testing)")
    group.addoption("--rsm-blender", help="a Python with the bpy module, or the Blender program, "
                                          "that renders the comparisons")
    group.addoption("--rsm-compare-cache", help="where Cycles references are cached")
    group.addoption("--rsm-report-dir", help="where the reports go (default: each test's "
                                             "tmp_path)")


def _slug(text):
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_")[-120:]


@pytest.fixture
def rsm_compare(request, tmp_path):
    """rsm_compare(blend, frame=None, samples=None, bounces=None, converged=False, noise=None,
    max_samples=None, denoise=False, blender=None) -> Comparison, its report in the test's
    folder."""
    config = request.config
    root = config.getoption("rsm_report_dir")
    calls = []

    def run(blend, **options):
        name = f"{os.path.splitext(os.path.basename(blend))[0]}-{len(calls)}"
        test = f"{os.path.splitext(os.path.basename(str(request.node.fspath)))[0]}-" \
               f"{request.node.name}"
        out = (os.path.join(root, _slug(test), name) if root
               else os.path.join(str(tmp_path), name))
        options.setdefault("blender", config.getoption("rsm_blender"))
        options.setdefault("cache", config.getoption("rsm_compare_cache"))
        result = compare(blend, out, **options)
        calls.append(result)
        request.node.user_properties.append(("rsm_report", result.report))
        return result
    return run
