"""Many lights against Cycles (issue 19): the Cornell box lit only by 400 point lights of
0.02 W (8 W in all), and the same with one 100 W light among them
(tests/blender/many_light_scenes.py), at 256 x 256 with the default settings and one bounce,
against Cycles with max_bounces 1. Past 16 lights the plan keeps maps only for the lights that
matter alone (here none, and the strong light) and samples the rest from a light tree, shadowed
by rays, their bounce carried by the bounce points (csrc/rsm_many_lights.h).

The references (256 samples, Cycles without its light tree, as every reference of the suite)
are noisy with 400 lights: their noise (two seeds, tests/figures.json's reference_noise) is
taken out of the error in quadrature, as the issue asks. Figures go to stdout (pytest -s) and
tests/out/figures.txt; the thresholds are the measured figures of tests/figures.json plus
their margins; the issue's target (|bias| <= 2 %, relative RMSE <= 10 % with the reference's
noise taken out) is asserted beside them.
"""

import math

import pytest

import blender_harness as bh
import figure_table
import render_report

pytestmark = pytest.mark.blender

TARGET_BIAS, TARGET_REL_RMSE = 0.02, 0.10  # issue 19's "done when"


@pytest.mark.parametrize("scene", ["cornell_many_400", "cornell_strong_400"])
def test_many_lights_vs_cycles(blender, scene, cycles_reference, rsm):
    """The image against Cycles at one bounce: relative RMSE, mean and the share of pixels off
    by more than 0.016 in display value; with the error without the bounce beside it."""
    case = f"many_lights_vs_cycles/{scene}"
    entry = figure_table.load()["cases"][case]
    bounces, res = entry["cycles_bounces"], bh.res_for(blender, scene)
    ref = cycles_reference(blender, scene, bounces=bounces, res=res)
    r = rsm(blender, scene, res=res, **entry["rsm"])
    blender_id = bh.BLENDER_IDS[blender]
    direct = rsm(blender, scene, res=res, **dict(entry["rsm"], indirect=False))
    figures, failures = render_report.compare_with_cycles(
        case, blender_id, r.image, ref.image, checks=("rel_rmse", "mean_ratio", "fail_share"),
        extra={"rel_rmse_direct_only": bh.rel_rmse(direct.image, ref.image)})
    noise = entry["reference_noise"].get(blender_id, 0.0)
    rel_rmse_noise_out = math.sqrt(max(figures["rel_rmse"] ** 2 - noise ** 2, 0.0))
    bias = figures["mean_ratio"] - 1.0
    bh.record(f"many_lights_vs_cycles[{blender}-{scene}-{bounces}]", version=r.version, res=res,
              **figures, reference_noise=noise, rel_rmse_noise_out=rel_rmse_noise_out,
              rsm_s=r.seconds, cycles_s=ref.seconds,
              cycles_samples=bh.CYCLES_SAMPLES[(scene, bounces)])
    assert not failures, "\n".join(failures)
    assert abs(bias) <= TARGET_BIAS, f"bias {bias:+.4f} beyond the issue's target"
    assert rel_rmse_noise_out <= TARGET_REL_RMSE, (
        f"relative RMSE {rel_rmse_noise_out:.4f} (noise out) beyond the issue's target")
