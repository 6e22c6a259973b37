"""Bounce light that does not leak: two rooms parted by a thin wall (10 cm, then 1 cm), one lit
by a spot and the other with no light of its own, against Cycles with one bounce.

In Cycles no light reaches the unlit room. Without visibility every RSM texel lights every
receiver facing it, so the unlit room's back wall fills with light from the lit room's floor;
with ray-traced visibility (the default) the wall blocks it.
"""

import pytest

import blender_harness as bh

pytestmark = pytest.mark.blender

SCENES = ["thin_wall_10cm", "thin_wall_1cm"]

# The unlit room's mean may differ from Cycles' by at most this share of the lit room's mean
# (Cycles' own value): issue 12 asks for 2 %; the default visibility measures under 0.1 %.
LEAK_SHARE = 0.005
# Without visibility the leak must show above this share, or the scene could not catch one.
NO_VISIBILITY_LEAK = 0.02
# The lit room's mean against Cycles' (the direct light and the bounce inside it).
LIT_MEAN_TOLERANCE = 0.015


def room_mean(result, regions, side):
    return float(bh.region_mean(result.image, regions[f"{side}_floor"] |
                                regions[f"{side}_back"]).mean())


@pytest.mark.parametrize("scene", SCENES)
def test_no_light_leaks_through_a_thin_wall(blender, scene, cycles_reference, rsm):
    ref = cycles_reference(blender, scene, bounces=1)
    lit_ref, unlit_ref = (room_mean(ref, ref.regions, side) for side in ("lit", "unlit"))
    assert lit_ref > 0.0
    r = rsm(blender, scene)
    leaky = rsm(blender, scene, visibility="NONE")
    lit, unlit = (room_mean(r, ref.regions, side) for side in ("lit", "unlit"))
    leaked = room_mean(leaky, ref.regions, "unlit")
    bh.record(f"thin_wall_leak[{blender}-{scene}]", version=r.version,
              cycles_lit=lit_ref, cycles_unlit=unlit_ref, rsm_lit_ratio=lit / lit_ref,
              rsm_unlit_share=(unlit - unlit_ref) / lit_ref,
              no_visibility_unlit_share=(leaked - unlit_ref) / lit_ref, rsm_s=r.seconds,
              no_visibility_s=leaky.seconds)
    assert abs(unlit - unlit_ref) <= LEAK_SHARE * lit_ref, (
        f"unlit room: RSM {unlit:.5f} against Cycles {unlit_ref:.5f} (lit room {lit_ref:.4f})")
    assert leaked - unlit_ref > NO_VISIBILITY_LEAK * lit_ref, (
        f"without visibility the unlit room holds only {leaked:.5f}: the scene shows no leak")
    assert abs(lit / lit_ref - 1.0) <= LIT_MEAN_TOLERANCE, f"lit room RSM/Cycles = {lit / lit_ref:.4f}"
