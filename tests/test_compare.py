"""The comparison command and pytest plugin (addon/rsm_render/compare.py, testing.py), tried as
a new user would: on a .blend the project did not make, built with Blender's own operators
(primitives, an image texture, four lights) by examples/make_user_scene.py and saved with
bpy.ops.wm.save_as_mainfile.

The file is built once per Blender and kept in tests/.cache (a .blend differs byte for byte
each time it is saved, and the references are cached by its content); the comparison's Cycles
references are cached there too, so a run renders them only once.
"""

import hashlib
import os
import re
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import blender_harness as bh
import figure_table
import render_report
from rsm_render import metrics, testing

pytestmark = pytest.mark.blender

MAKE_SCENE = os.path.join(bh.REPO, "examples", "make_user_scene.py")
COMPARE_CACHE = os.path.join(bh.CACHE_DIR, "compare")
RES = 96  # the scene's width in pixels (height 72): small, for the suite's time
CASE = "compare/user_scene"
# The figures of the image the table pins (tests/figures.json), by the names report.json uses,
# and their bounds (not FLIP: Blender 3.4's Python has no flip-evaluator).
PINNED = {"rel_rmse": "upper", "mean_ratio": "both", "fail_share": "upper"}


def executable(blender):
    """The executable rsm_render.testing runs for one of blender_harness.BLENDERS."""
    return bh.BLENDERS[blender][0]


def user_blend(blender):
    """The new user's .blend for this Blender, built once per version of the builder script."""
    with open(MAKE_SCENE, "rb") as f:
        key = hashlib.sha256(f.read() + bh.blender_version(blender).encode()).hexdigest()[:16]
    path = os.path.join(bh.CACHE_DIR, f"user_scene-{blender}-{key}", "user_scene.blend")
    if not os.path.exists(path):
        tmp = path + f".{os.getpid()}.tmp.blend"
        cmd = bh.script_command(blender, MAKE_SCENE, tmp, "--res", str(RES))
        run = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        assert run.returncode == 0 and os.path.exists(tmp), run.stdout + run.stderr
        os.replace(tmp, path)
    return path


@pytest.fixture(scope="session")
def first_run(blender, tmp_path_factory):
    """The command run once on the user's file: (blend, Comparison)."""
    blend = user_blend(blender)
    out = tmp_path_factory.mktemp(f"compare-{blender}")
    return blend, testing.compare(blend, str(out), bounces=1, cache=COMPARE_CACHE,
                                  blender=executable(blender))


def test_report_figures_agree_with_the_tests_comparison_code(blender, first_run):
    """report.json's figures are what the tests' code (blender_harness, render_report with
    OpenImageIO, FLIP) computes from the images the command saved; the page shows them with
    its images, the plan and the export's warning."""
    _, result = first_run
    with np.load(result.data["images"]) as d:
        images = {k: d[k] for k in d.files}
    assert images["rsm"].shape == (RES * 3 // 4, RES, 4)
    for part, a, b in (("image", "rsm", "cycles"), ("direct", "rsm_direct", "cycles_direct"),
                       ("indirect", "rsm_indirect", "cycles_indirect")):
        figures = result.figures[part]
        img, ref = images[a], images[b]
        assert figures["rel_rmse"] == pytest.approx(bh.rel_rmse(img, ref), rel=1e-12), part
        assert figures["mean_ratio"] == pytest.approx(bh.mean_ratio(img, ref), rel=1e-12), part
        share, mean_diff, max_diff = render_report.fail_share(img, ref)  # OpenImageIO's
        assert figures["fail_share"] == share, part
        assert figures["display_mean_diff"] == pytest.approx(mean_diff, rel=1e-6), part
        assert figures["display_max_diff"] == pytest.approx(max_diff, rel=1e-6), part
        if blender == "blender3":  # Blender 3.4's Python has no flip-evaluator
            assert figures["flip"] is None
        else:
            assert figures["flip"] == pytest.approx(metrics.flip_error(img, ref), rel=1e-9)
    np.testing.assert_array_equal(images["rsm_indirect"], images["rsm"] - images["rsm_direct"])
    times = result.times
    assert times["ratio"] == pytest.approx(times["cycles"] / times["rsm"])
    with open(result.report) as f:
        page = f.read()
    folder = os.path.dirname(result.report)
    for name in ("rsm", "cycles", "rsm-diff", "rsm_direct", "rsm_indirect-diff"):
        assert os.path.getsize(os.path.join(folder, f"{name}.png")) > 0, name
        assert f"src='{name}.png'" in page, name
    assert f"{100 * result.figures['image']['rel_rmse']:.2f}%" in page
    assert "Glossy BSDF" in page and "Glossy BSDF" in result.data["warnings"][0]
    assert [p["light"] for p in result.data["plan"]] == ["Light", "Spot", "Area", "Sun"]
    assert "shadow faces see nothing visible" in page  # the plan's skipped cube faces
    bh.record(f"compare_user_scene[{blender}]", version=result.data["blender"],
              **{k: v for k, v in result.figures["image"].items() if v is not None},
              rsm_s=times["rsm"], cycles_s=times["cycles"], ratio=times["ratio"])


def test_rerun_renders_only_rsm_and_stays_within_the_table(blender, first_run, rsm_compare):
    """Through the plugin's fixture: the references come from the cache, RSM's figures are the
    first run's (its image is deterministic), and they are within tests/figures.json."""
    blend, first = first_run
    again = rsm_compare(blend, bounces=1, cache=COMPARE_CACHE, blender=executable(blender))
    assert again.data["cycles"]["cached"] and again.data["cycles"]["rendered_now"] == []
    assert again.figures == first.figures
    image = again.figures["image"]
    failures = [m for m in (figure_table.check(CASE, k, bh.BLENDER_IDS[blender], image[k],
                                               bound=bound)
                            for k, bound in PINNED.items()) if m]
    assert not failures, "\n".join(failures) + f"\nreport: {again.report}"


def test_plugin_fails_a_test_whose_threshold_the_scene_misses(tmp_path):
    """A pytest run of a user's test file with the plugin (in bpy 4.5; the command under both
    Blenders is the tests above): the threshold the scene meets passes, the one it misses
    fails with the figure, its limit and the report's path."""
    blend = user_blend("bpy")
    (tmp_path / "pytest.ini").write_text("[pytest]\n")  # the user's project, not this one
    (tmp_path / "test_shots.py").write_text(textwrap.dedent(f"""
        BLEND = {blend!r}

        def test_within(rsm_compare):
            rsm_compare(BLEND, bounces=1).check(rel_rmse=1.0, bias=0.5)

        def test_over(rsm_compare):
            rsm_compare(BLEND, bounces=1).check(rel_rmse=0.01, bias=0.5)
    """))
    env = dict(os.environ, PYTHONPATH=os.path.join(bh.REPO, "addon"))
    run = subprocess.run(
        [sys.executable, "-m", "pytest", "-p", "rsm_render.testing", "-p", "no:cacheprovider",
         "-q", "--rsm-compare-cache", COMPARE_CACHE, "--rsm-blender", executable("bpy"),
         "--rsm-report-dir", str(tmp_path / "reports"), "test_shots.py"],
        cwd=tmp_path, capture_output=True, text=True, timeout=600, env=env)
    out = run.stdout + run.stderr
    assert run.returncode == 1, out
    assert "1 failed, 1 passed" in out, out
    assert re.search(r"rel_rmse = 0\.[0-9]+, over the limit 0\.01$", out, re.M), out
    report = os.path.join(str(tmp_path / "reports"), "test_shots-test_over", "user_scene-0",
                          "report.html")
    assert f"report: {report}" in out and os.path.exists(report), out


def test_denoise_adds_cycles_with_oidn_at_rsm_s_time(blender, first_run, tmp_path):
    """--denoise: Cycles + OpenImageDenoise at the samples nearest RSM's time, with another seed
    than the reference's, compared with the reference; Blender 3.4 (built without
    OpenImageDenoise) says so instead."""
    blend, first = first_run
    result = testing.compare(blend, str(tmp_path / "out"), bounces=1, denoise=True,
                             cache=COMPARE_CACHE, blender=executable(blender))
    assert result.figures["image"] == first.figures["image"]
    oidn = result.data["cycles_oidn"]
    if blender == "blender3":
        assert oidn is None and "cycles_oidn" not in result.figures
        assert any("without OpenImageDenoise" in n for n in result.data["notes"])
        return
    assert oidn["settings"]["denoise"] and oidn["settings"]["denoiser"] == "OPENIMAGEDENOISE"
    assert oidn["settings"]["seed"] != result.data["cycles"]["reference"]["seed"]
    assert oidn["samples"] >= 1 and result.times["cycles_oidn"] == oidn["seconds"]
    with np.load(result.data["images"]) as d:
        assert result.figures["cycles_oidn"]["rel_rmse"] == pytest.approx(
            bh.rel_rmse(d["cycles_oidn"], d["cycles"]), rel=1e-12)
    with open(result.report) as f:
        assert "src='cycles_oidn.png'" in f.read()


def test_command_says_what_is_wrong(tmp_path):
    """No bpy module: exit 3 and how to run it; a missing file or a bad option: exit 4 and
    which (before any render)."""
    env = dict(os.environ, PYTHONPATH=os.path.join(bh.REPO, "addon"))
    missing = str(tmp_path / "missing.blend")
    cases = (("/usr/bin/python3", [missing], 3, "needs Blender"),
             (sys.executable, [missing], 4, f"{missing}: no such file"),
             (sys.executable, [missing, "--samples", "0"], 4, "--samples 0: too small"))
    for python, args, status, message in cases:
        run = subprocess.run([python, "-m", "rsm_render.compare", *args], capture_output=True,
                             text=True, timeout=120, env=env, cwd=tmp_path)
        assert (run.returncode, message in run.stderr) == (status, True), run.stderr


def test_converged_reference_quadruples_samples_until_its_noise_is_low(blender, first_run,
                                                                       tmp_path):
    """--converged: two seeds without denoiser or adaptive sampling, their noise measured and
    reported; a noise target not reached within --max-samples is said so. (Targets the
    file's 32 samples meet or miss, to keep it quick.)"""
    blend, _ = first_run
    options = dict(bounces=1, converged=True, cache=COMPARE_CACHE, blender=executable(blender))
    met = testing.compare(blend, str(tmp_path / "met"), noise=0.5, **options)
    ref, noise = met.data["cycles"]["reference"], met.data["cycles"]["noise"]
    assert (ref["samples"], ref["denoise"], ref["adaptive"], ref["seed"]) == (32, False, False, 1)
    assert 0.0 < noise <= 0.5
    assert not any("The Cycles reference is denoised" in n for n in met.data["notes"])
    missed = testing.compare(blend, str(tmp_path / "missed"), noise=noise / 2, max_samples=64,
                             **options)
    assert missed.data["cycles"]["noise"] == noise  # the same two renders, from the cache
    assert missed.data["cycles"]["rendered_now"] == []
    assert any("128 samples would pass --max-samples (64)" in n for n in missed.data["notes"])
