"""Light from the world and from emissive surfaces against Cycles: direct light only (Cycles
with max_bounces 0), their shadows traced, and with their bounce (Cycles with max_bounces 1,
RSM with its bounce points seeded by that light, csrc/rsm_bounces.h): Suzanne on a plane under
a constant white world, and under a sky map with a bright sun in it (tests/blender/
world_scenes.py makes the map); the Cornell box lit only by an emissive quad under its
ceiling; a room lit only by the sky through its window.

Blender 4.5 renders them at 256 x 256, Blender 3.4 at 128 x 128 (blender_harness.SCENE_RES:
their Cycles references are the suite's slowest).

Figures go to stdout (pytest -s) and tests/out/figures.txt; the thresholds are the measured
figures of tests/figures.json plus their margins; each comparison is a row of
tests/out/report.html. The issue's target (|bias| <= 1 %, relative RMSE <= 5 % with the
reference's noise taken out) is asserted beside them.
"""

import math

import pytest

import blender_harness as bh
import figure_table
import render_report

pytestmark = pytest.mark.blender

TARGET_BIAS, TARGET_REL_RMSE = 0.01, 0.05  # issue 15's "done when"


# Each case renders with the settings of its tests/figures.json entry ("rsm"): the direct
# light alone (0 bounces) or with one bounce, at the default samples. The Cornell box's lamp
# is in view, 40 times brighter than the image's mean: its edge pixels take their share of it
# measured finer than the camera samples (csrc/rsm_coverage.h). Indoors, a point of the sky
# room sees the sky through the window only, and the world's guide (csrc/rsm_world.h) aims
# half its rays there.


def _compare(case, blender, scene, cycles_reference, rsm,
             targets=(TARGET_BIAS, TARGET_REL_RMSE)):
    """Compare the case's RSM render with its Cycles reference against tests/figures.json,
    and against the issue's targets (|bias|, relative RMSE with the reference's noise out)."""
    target_bias, target_rel_rmse = targets
    entry = figure_table.load()["cases"][case]
    bounces, res = entry["cycles_bounces"], bh.res_for(blender, scene)
    ref = cycles_reference(blender, scene, bounces=bounces, res=res)
    r = rsm(blender, scene, res=res, **entry["rsm"])
    blender_id = bh.BLENDER_IDS[blender]
    extra = {}
    if bounces > 0:  # the error of the same render without its bounce, for scale
        direct = rsm(blender, scene, res=res, **dict(entry["rsm"], indirect=False))
        extra["rel_rmse_direct_only"] = bh.rel_rmse(direct.image, ref.image)
    figures, failures = render_report.compare_with_cycles(
        case, blender_id, r.image, ref.image, checks=("rel_rmse", "mean_ratio", "fail_share"),
        extra=extra)
    noise = entry["reference_noise"].get(blender_id, 0.0)
    rel_rmse_denoised = math.sqrt(max(figures["rel_rmse"] ** 2 - noise ** 2, 0.0))
    bias = figures["mean_ratio"] - 1.0
    bh.record(f"{case.split('/')[0]}[{blender}-{scene}-{bounces}]", version=r.version, res=res,
              **figures, reference_noise=noise, rel_rmse_noise_out=rel_rmse_denoised,
              rsm_s=r.seconds, cycles_s=ref.seconds,
              cycles_samples=bh.CYCLES_SAMPLES[(scene, bounces)])
    assert not failures, "\n".join(failures)
    assert abs(bias) <= target_bias, f"bias {bias:+.4f} beyond the issue's target"
    assert rel_rmse_denoised <= target_rel_rmse, (
        f"relative RMSE {rel_rmse_denoised:.4f} (noise out) beyond the issue's target")


@pytest.mark.parametrize("scene", ["world_suzanne", "world_hdri", "sky_room"])
def test_world_vs_cycles(blender, scene, cycles_reference, rsm):
    """The world's light (shadowed) against Cycles with max_bounces 0: mean, relative RMSE and
    the share of pixels off by more than 0.016 in display value."""
    _compare(f"world_vs_cycles/{scene}", blender, scene, cycles_reference, rsm)


def test_emitter_vs_cycles(blender, cycles_reference, rsm):
    """The Cornell box lit only by its emissive ceiling quad, against Cycles with max_bounces
    0: the quad's light on the room, with its shadows, and the quad itself as seen."""
    _compare("emitter_vs_cycles/cornell_emitter", blender, "cornell_emitter", cycles_reference,
             rsm)


@pytest.mark.parametrize("scene", ["world_suzanne", "world_hdri", "sky_room"])
def test_world_bounce_vs_cycles(blender, scene, cycles_reference, rsm):
    """The world's light and its bounce against Cycles with max_bounces 1: Suzanne lit from
    below by the plane, the plane by her, the sky room by its walls; the error without the
    bounce beside it."""
    _compare(f"world_vs_cycles/{scene}_1", blender, scene, cycles_reference, rsm)


def test_emitter_bounce_vs_cycles(blender, cycles_reference, rsm):
    """The Cornell box lit by its ceiling quad and that light's bounce (the walls' colour on
    each other) against Cycles with max_bounces 1."""
    _compare("emitter_vs_cycles/cornell_emitter_1", blender, "cornell_emitter", cycles_reference,
             rsm)
