"""One bounce of indirect light: the RSM engine with indirect on against Cycles with
max_bounces 1, colour bleeding in the Cornell box, and a contact scene that must stay finite.

Figures go to stdout (pytest -s) and to tests/out/figures.txt; the thresholds are the measured
figures of tests/figures.json plus their margins, and every comparison with Cycles is a row of
tests/out/report.html.
"""

import numpy as np
import pytest

import blender_harness as bh
import figure_table
import render_report

pytestmark = pytest.mark.blender

WITH_INDIRECT = {"indirect": True}
BOX_ON_FLOOR_ALBEDO_MAX = 0.8  # the largest channel of its colours (scenes.build_box_on_floor)
DIRECT_ONLY = {"indirect": False}


@pytest.mark.parametrize("scene", ["cornell_spot", "sun_room"])
def test_indirect_vs_cycles(blender, scene, cycles_reference, rsm):
    """One bounce against Cycles with max_bounces 1: mean, relative RMSE and the share of
    pixels off by more than 0.016 in display value; the direct-only error beside them."""
    ref = cycles_reference(blender, scene, bounces=1)
    ref0 = cycles_reference(blender, scene, bounces=0)
    indirect = rsm(blender, scene, **WITH_INDIRECT)
    direct = rsm(blender, scene, **DIRECT_ONLY)
    extra = {"rel_rmse_direct_only": bh.rel_rmse(direct.image, ref.image),
             "cycles_indirect_share": 1.0 - float(np.mean(ref0.rgb()) / np.mean(ref.rgb()))}
    figures, failures = render_report.compare_with_cycles(
        f"indirect_vs_cycles/{scene}", bh.BLENDER_IDS[blender], indirect.image, ref.image,
        checks=("rel_rmse", "mean_ratio", "fail_share"), extra=extra)
    bh.record(f"indirect_vs_cycles[{blender}-{scene}]", version=indirect.version, **figures,
              rsm_s=indirect.seconds, cycles_s=ref.seconds,
              cycles_samples=bh.CYCLES_SAMPLES[(scene, 1)])
    assert not failures, "\n".join(failures)


# Four bounces, Cycles' default; two were measured as well (the closing note of issue 14) and
# are left out here for the suite's time: their references are half a minute each, cold.
@pytest.mark.parametrize("bounces", [4])
@pytest.mark.parametrize("scene", ["cornell_spot", "sun_room"])
def test_bounces_vs_cycles(blender, scene, bounces, cycles_reference, rsm):
    """Four diffuse bounces against Cycles with as many: mean, relative RMSE and the share of
    pixels off by more than 0.016; the one-bounce render's error beside them shows what the
    further bounces bring."""
    ref = cycles_reference(blender, scene, bounces=bounces)
    r = rsm(blender, scene, indirect=True, bounces=bounces)
    one = rsm(blender, scene, **WITH_INDIRECT)
    extra = {"rel_rmse_one_bounce": bh.rel_rmse(one.image, ref.image)}
    figures, failures = render_report.compare_with_cycles(
        f"bounces_vs_cycles/{scene}_{bounces}", bh.BLENDER_IDS[blender], r.image, ref.image,
        checks=("rel_rmse", "mean_ratio", "fail_share"), extra=extra)
    bh.record(f"bounces_vs_cycles[{blender}-{scene}-{bounces}]", version=r.version, **figures,
              rsm_s=r.seconds, one_bounce_s=one.seconds, cycles_s=ref.seconds,
              cycles_samples=bh.CYCLES_SAMPLES[(scene, bounces)])
    assert not failures, "\n".join(failures)


@pytest.mark.parametrize("surface", ["floor", "back"])
def test_colour_bleeding(blender, surface, cycles_reference, rsm):
    """White surfaces by the red wall are redder than by the green wall, as in Cycles.

    bleed = (R/G by the red wall) / (R/G by the green wall): 1 without indirect light; the
    figure is log(RSM's bleed) / log(Cycles' bleed), 1 when the two bleed alike.
    """
    ref = cycles_reference(blender, "cornell_spot", bounces=1)
    r = rsm(blender, "cornell_spot", **WITH_INDIRECT)
    by_red, by_green = ref.regions[f"{surface}_by_red"], ref.regions[f"{surface}_by_green"]
    assert by_red.sum() > 100 and by_green.sum() > 100, "regions too small to measure"
    bleed_cycles = bh.bleed(ref.image, ref.regions, surface)
    bleed_rsm = bh.bleed(r.image, ref.regions, surface)
    size = bh.bleed_log_ratio(r.image, ref, surface)
    bh.record(f"colour_bleeding[{blender}-{surface}]", version=r.version,
              cycles_bleed=bleed_cycles, rsm_bleed=bleed_rsm, log_bleed_rsm_over_cycles=size)
    # The back-wall patches span lit and unlit heights; the green wall is the brighter
    # secondary source, so both patches are greenish and the bleed is smaller there.
    assert bleed_cycles > 1.05, "the Cycles reference itself shows no colour bleeding"
    msg = figure_table.check(f"colour_bleeding/{surface}", "log_bleed_ratio",
                             bh.BLENDER_IDS[blender], size,
                             note=f"bleed RSM {bleed_rsm:.4f}, Cycles {bleed_cycles:.4f}")
    where = render_report.add(
        f"colour_bleeding/{surface} [{bh.BLENDER_IDS[blender]}]", r.image, ref.image,
        {"rsm_bleed": bleed_rsm, "cycles_bleed": bleed_cycles, "log_bleed_ratio": size},
        [msg] if msg else [])
    assert not msg, f"{msg}; images: {where}"


def test_box_on_floor(blender, rsm):
    """A box resting on a lit floor: receivers at distance 0 from pixel lights.

    Finite and non-negative everywhere. The bounce (the image with indirect light less the one
    without) is bounded at every pixel: a surface of albedo rho under a hemisphere no brighter
    than L reflects at most rho L; the gather has no visibility between texel and receiver, so
    lit surfaces hidden behind others count too, at most two deep here (the render plan's
    bound, csrc/rsm_reflective.h, assumes the same): 2 rho L, L the brightest pixel without the
    bounce (the floor under the spot). Its share of the image's mean is the measured one."""
    r = rsm(blender, "box_on_floor", **WITH_INDIRECT)
    d = rsm(blender, "box_on_floor", **DIRECT_ONLY)
    rgb, rgb0 = r.image[..., :3], d.image[..., :3]
    finite = np.isfinite(r.image)
    bounce = rgb.astype(np.float64) - rgb0
    share = float(bounce.mean() / rgb0.mean())
    bound = 2.0 * BOX_ON_FLOOR_ALBEDO_MAX * float(rgb0.max())
    bh.record(f"box_on_floor[{blender}]", version=r.version, nonfinite=int((~finite).sum()),
              max=float(np.nanmax(rgb)), bounce_max=float(np.nanmax(bounce)), bounce_bound=bound,
              bounce_share=share, rsm_s=r.seconds)
    assert finite.all(), f"{(~finite).sum()} non-finite values"
    assert (rgb >= 0).all(), f"negative radiance, min {rgb.min()}"
    assert bounce.min() > -1e-4, f"the bounce takes light away: {bounce.min()}"
    assert bounce.max() <= bound, f"bounce {bounce.max():.4f} above the bound {bound:.4f}"
    msg = figure_table.check("box_on_floor", "bounce_share", bh.BLENDER_IDS[blender], share)
    assert not msg, msg
