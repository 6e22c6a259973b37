"""The Principled BSDF against Cycles, in each Blender's own terms: its diffuse (Burley's with
its retro-reflection in 3.x, Lambert's in 4.x) in a Cornell box of one bounce.

Thresholds are the measured figures of tests/figures.json plus their margins; each comparison
is a row of tests/out/report.html.
"""

import numpy as np
import pytest

import blender_harness as bh
import render_report

pytestmark = pytest.mark.blender

# Issue 13's target for the Principled Cornell box: the image's mean within 2 % of Cycles'.
PRINCIPLED_MEAN_TARGET = 0.02


def test_principled_cornell_vs_cycles(blender, cycles_reference, rsm):
    """scenes.py's Cornell box with every surface a Principled BSDF of roughness 1 and no
    specular, one bounce, against Cycles with max_bounces 1: mean (within the issue's 2 %, and
    within its measured figure), relative RMSE and the share of pixels off by more than 0.016
    in display value. The Diffuse BSDF box's mean ratio beside it shows what the Principled
    diffuse changes."""
    scene = "cornell_principled"
    ref = cycles_reference(blender, scene, bounces=1)
    r = rsm(blender, scene, indirect=True)
    lambert_ref = cycles_reference(blender, "cornell_spot", bounces=1)
    extra = {"cycles_principled_over_diffuse": float(np.mean(ref.rgb()) /
                                                     np.mean(lambert_ref.rgb()))}
    figures, failures = render_report.compare_with_cycles(
        "materials_vs_cycles/cornell_principled", bh.BLENDER_IDS[blender], r.image, ref.image,
        checks=("rel_rmse", "mean_ratio", "fail_share"), extra=extra)
    bh.record(f"principled_cornell_vs_cycles[{blender}]", version=r.version, **figures,
              rsm_s=r.seconds, cycles_s=ref.seconds,
              cycles_samples=bh.CYCLES_SAMPLES[(scene, 1)])
    assert not failures, "\n".join(failures)
    assert abs(figures["mean_ratio"] - 1.0) <= PRINCIPLED_MEAN_TARGET, (
        f"mean {figures['mean_ratio']:.4f} of Cycles', beyond the issue's "
        f"{PRINCIPLED_MEAN_TARGET:.0%}")
