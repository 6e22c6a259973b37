"""Direct light of the RSM engine, rendered through Blender: an analytic scene, and four
scenes against Cycles with max_bounces 0 (direct light only).

Figures go to stdout (pytest -s) and to tests/out/figures.txt; the thresholds are the measured
figures of tests/figures.json plus their margins, and every comparison with Cycles is a row of
tests/out/report.html.
"""

import math

import numpy as np
import pytest

import blender_harness as bh
import figure_table
import render_report

pytestmark = pytest.mark.blender

DIRECT_ONLY = {"indirect": False}


def test_plane_point_analytic(blender, rsm):
    """Radiance at the foot of a point light over a white plane: rho/pi * P/(4 pi h^2)."""
    r = rsm(blender, "plane_point", regions=True, **DIRECT_ONLY)
    info = r.info
    expected = info["albedo"] / math.pi * info["power"] / (4 * math.pi * info["height"] ** 2)
    mask = r.regions["foot"]
    assert mask.sum() == 4, "the foot region should be the 2x2 central pixels"
    foot = bh.region_mean(r.image, mask)  # RGB
    err = float(np.max(np.abs(foot / expected - 1.0)))
    bh.record(f"plane_point_analytic[{blender}]", version=r.version, expected=expected,
              foot_r=float(foot[0]), foot_g=float(foot[1]), foot_b=float(foot[2]),
              max_rel_err=err, render_s=r.seconds)
    msg = figure_table.check("plane_point_analytic", "max_rel_err", bh.BLENDER_IDS[blender], err,
                             note=f"foot radiance {foot} vs analytic {expected:.5f}")
    assert not msg, msg


@pytest.mark.parametrize("scene", ["cornell_spot", "sun_room", "cornell_point", "cornell_area"])
def test_direct_vs_cycles(blender, scene, cycles_reference, rsm):
    """Direct light only, against Cycles with max_bounces 0: the mean, the relative RMSE and
    the share of pixels whose display values differ by more than 0.016 (OpenImageIO)."""
    ref = cycles_reference(blender, scene, bounces=0)
    r = rsm(blender, scene, **DIRECT_ONLY)
    assert r.image.shape == ref.image.shape
    figures, failures = render_report.compare_with_cycles(
        f"direct_vs_cycles/{scene}", bh.BLENDER_IDS[blender], r.image, ref.image,
        checks=("rel_rmse", "mean_ratio", "fail_share"))
    bh.record(f"direct_vs_cycles[{blender}-{scene}]", version=r.version, **figures,
              rsm_s=r.seconds, cycles_s=ref.seconds, cycles_samples=bh.CYCLES_SAMPLES[(scene, 0)])
    assert not failures, "\n".join(failures)
