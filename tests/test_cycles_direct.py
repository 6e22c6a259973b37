"""Direct light of the RSM engine, rendered through Blender: an analytic scene, and four
scenes against Cycles with max_bounces 0 (direct light only).

Figures go to stdout (pytest -s) and to tests/out/figures.txt.
"""

import math

import numpy as np
import pytest

import blender_harness as bh

pytestmark = pytest.mark.blender

DIRECT_ONLY = {"indirect": False}


def test_plane_point_analytic(blender, rsm):
    """Radiance at the foot of a point light over a white plane: rho/pi * P/(4 pi h^2)."""
    r = rsm(blender, "plane_point", regions=True, **DIRECT_ONLY)
    info = r.info
    expected = info["albedo"] / math.pi * info["power"] / (4 * math.pi * info["height"] ** 2)
    assert math.isclose(expected, info["expected_foot"], rel_tol=1e-12)
    mask = r.regions["foot"]
    assert mask.sum() == 4, "the foot region should be the 2x2 central pixels"
    foot = bh.region_mean(r.image, mask)  # RGB
    err = foot / expected - 1.0
    bh.record(f"plane_point_analytic[{blender}]", version=r.version, expected=expected,
              foot_r=float(foot[0]), foot_g=float(foot[1]), foot_b=float(foot[2]),
              max_rel_err=float(np.max(np.abs(err))), render_s=r.seconds)
    # Measured 2026-12-14, both Blenders: RSM 5.0657 for the analytic 5.0661 (-0.006 %);
    # Cycles' own pixel there is 5.0658.
    assert np.all(np.abs(err) < 0.005), f"foot radiance {foot} vs analytic {expected:.5f}"


@pytest.mark.parametrize("scene", ["cornell_spot", "sun_room", "cornell_point", "cornell_area"])
def test_direct_vs_cycles(blender, scene, cycles_reference, rsm):
    ref = cycles_reference(blender, scene, bounces=0)
    r = rsm(blender, scene, **DIRECT_ONLY)
    assert r.image.shape == ref.image.shape
    ratio = bh.mean_ratio(r.image, ref.image)
    err = bh.rel_rmse(r.image, ref.image)
    bh.record(f"direct_vs_cycles[{blender}-{scene}]", version=r.version,
              mean_ratio=ratio, rel_rmse=err, rsm_s=r.seconds, cycles_s=ref.seconds,
              cycles_samples=bh.CYCLES_SAMPLES[(scene, 0)])
    # Cycles' reference noise is below 1 % rel RMSE (blender_harness.CYCLES_SAMPLES).
    # Measured 2026-12-14 at the defaults (16 camera samples, exact hard shadows), (mean ratio,
    # rel RMSE), 4.5 | 3.4; what is left is the edges' anti-aliasing (sun room: 6.5 % at 8
    # samples, 2.1 % at 32):
    #   cornell_spot   1.0000, 1.8 %  | 1.0000, 2.0 %
    #   sun_room       1.0002, 4.6 %  | 1.0002, 4.5 %   (16 % with the biased, filtered test)
    #   cornell_point  1.0000, 0.54 % | 1.0000, 0.54 %
    #   cornell_area   1.0006, 2.5 %  | 1.0005, 2.5 %   (2x2 parts, each with a shadow map)
    assert abs(ratio - 1.0) < 0.01, f"mean brightness RSM/Cycles = {ratio:.4f}"
    assert err < 0.05, f"rel RMSE RSM vs Cycles = {err:.4f}"
