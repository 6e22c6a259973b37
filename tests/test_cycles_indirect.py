"""One bounce of indirect light: the RSM engine with indirect on against Cycles with
max_bounces 1, colour bleeding in the Cornell box, and a contact scene that must stay finite.

Figures go to stdout (pytest -s) and to tests/out/figures.txt.
"""

import math

import numpy as np
import pytest

import blender_harness as bh

pytestmark = pytest.mark.blender

WITH_INDIRECT = {"indirect": True}
DIRECT_ONLY = {"indirect": False}


@pytest.mark.parametrize("scene", ["cornell_spot", "sun_room"])
def test_indirect_vs_cycles(blender, scene, cycles_reference, rsm):
    ref = cycles_reference(blender, scene, bounces=1)
    ref0 = cycles_reference(blender, scene, bounces=0)
    indirect = rsm(blender, scene, **WITH_INDIRECT)
    direct = rsm(blender, scene, **DIRECT_ONLY)
    ratio = bh.mean_ratio(indirect.image, ref.image)
    err_indirect = bh.rel_rmse(indirect.image, ref.image)
    err_direct = bh.rel_rmse(direct.image, ref.image)
    bh.record(f"indirect_vs_cycles[{blender}-{scene}]", version=indirect.version,
              mean_ratio=ratio, rel_rmse_indirect=err_indirect, rel_rmse_direct=err_direct,
              rmse_ratio=err_indirect / err_direct,
              cycles_indirect_share=1.0 - float(np.mean(ref0.rgb()) / np.mean(ref.rgb())),
              rsm_s=indirect.seconds, cycles_s=ref.seconds,
              cycles_samples=bh.CYCLES_SAMPLES[(scene, 1)])
    # Cycles' bounce-1 references have 1.2 % (cornell_spot) and 1.7 % (sun_room) rel RMSE
    # of noise; the indirect light is 38-39 % (cornell_spot) and 30 % (sun_room) of their
    # mean (cycles_indirect_share). Measured 2026-12-14 (mean ratio; RMSE with/without
    # indirect), 4.5 | 3.4:
    #   cornell_spot  1.048; 0.077/0.490 = 0.16 | 1.048; 0.076/0.477 = 0.16
    #   sun_room      1.024; 0.131/0.450 = 0.29 | 1.024; 0.130/0.450 = 0.29
    assert abs(ratio - 1.0) < 0.05, f"mean brightness RSM/Cycles = {ratio:.4f}"
    assert err_indirect < 0.5 * err_direct, (
        f"rel RMSE with indirect {err_indirect:.4f} is not under half of direct-only "
        f"{err_direct:.4f}")


def _red_over_green(image, mask):
    m = bh.region_mean(image, mask)
    return float(m[0] / m[1])


@pytest.mark.parametrize("surface", ["floor", "back"])
def test_colour_bleeding(blender, surface, cycles_reference, rsm):
    """White surfaces by the red wall are redder than by the green wall, as in Cycles.

    bleed = (R/G by the red wall) / (R/G by the green wall): 1 without indirect light.
    """
    ref = cycles_reference(blender, "cornell_spot", bounces=1)
    r = rsm(blender, "cornell_spot", **WITH_INDIRECT)
    by_red, by_green = ref.regions[f"{surface}_by_red"], ref.regions[f"{surface}_by_green"]
    assert by_red.sum() > 100 and by_green.sum() > 100, "regions too small to measure"
    figures = {}
    for name, img in (("cycles", ref.image), ("rsm", r.image)):
        rg_red, rg_green = _red_over_green(img, by_red), _red_over_green(img, by_green)
        figures[name] = (rg_red, rg_green, rg_red / rg_green)
    bleed_cycles, bleed_rsm = figures["cycles"][2], figures["rsm"][2]
    size = math.log(bleed_rsm) / math.log(bleed_cycles)
    bh.record(f"colour_bleeding[{blender}-{surface}]", version=r.version,
              cycles_rg_by_red=figures["cycles"][0], cycles_rg_by_green=figures["cycles"][1],
              cycles_bleed=bleed_cycles, rsm_rg_by_red=figures["rsm"][0],
              rsm_rg_by_green=figures["rsm"][1], rsm_bleed=bleed_rsm,
              log_bleed_rsm_over_cycles=size)
    # Measured 2026-12-14, bleed Cycles / RSM (log ratio), 4.5 | 3.4:
    #   floor  1.446 / 1.358 (0.83) | 1.421 / 1.343 (0.84)
    #   back   1.147 / 1.169 (1.14) | 1.140 / 1.158 (1.12)
    # (the back-wall patches span lit and unlit heights; the green wall is the brighter
    # secondary source, so both patches are greenish and the ratio is smaller there)
    assert bleed_cycles > 1.05, "the Cycles reference itself shows no colour bleeding"
    assert bleed_rsm > 1.0, f"RSM: no colour bleeding (bleed {bleed_rsm:.3f})"
    assert 0.5 < size < 2.0, (
        f"RSM's colour bleeding log(bleed) is {size:.2f} x Cycles' ({bleed_rsm:.3f} vs "
        f"{bleed_cycles:.3f})")


def test_box_on_floor_finite(blender, rsm):
    """A box resting on a lit floor: receivers at distance 0 from pixel lights."""
    r = rsm(blender, "box_on_floor", **WITH_INDIRECT)
    rgb = r.image[..., :3]
    finite = np.isfinite(r.image)
    bh.record(f"box_on_floor[{blender}]", version=r.version, nonfinite=int((~finite).sum()),
              max=float(np.nanmax(rgb)), mean=float(np.nanmean(rgb)), rsm_s=r.seconds)
    # Measured 2026-12-14: all finite, max 2.05 (4.5) / 2.04 (3.4).
    assert finite.all(), f"{(~finite).sum()} non-finite values"
    assert (rgb >= 0).all(), f"negative radiance, min {rgb.min()}"
    assert rgb.mean() > 0, "the image is black"
