"""Bounce light that does not leak: two rooms parted by a thin wall (10 cm, then 1 cm), one lit
by a spot and the other with no light of its own, against Cycles with one bounce.

In Cycles no light reaches the unlit room. Without visibility every RSM texel lights every
receiver facing it, so the unlit room's back wall fills with light from the lit room's floor;
with ray-traced visibility (the default) the wall blocks it.
"""

import pytest

import blender_harness as bh
import figure_table

pytestmark = pytest.mark.blender

SCENES = ["thin_wall_10cm", "thin_wall_1cm"]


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
    figures = {"unlit_share": (unlit - unlit_ref) / lit_ref,
               "no_visibility_unlit_share": (leaked - unlit_ref) / lit_ref,
               "lit_mean_ratio": lit / lit_ref}
    bh.record(f"thin_wall_leak[{blender}-{scene}]", version=r.version, cycles_lit=lit_ref,
              cycles_unlit=unlit_ref, rsm_s=r.seconds, no_visibility_s=leaky.seconds, **figures)
    bounds = {"unlit_share": "upper", "no_visibility_unlit_share": "lower",
              "lit_mean_ratio": "both"}
    failures = [m for m in (figure_table.check(f"thin_wall_leak/{scene}", k,
                                               bh.BLENDER_IDS[blender], v, bound=bounds[k])
                            for k, v in figures.items()) if m]
    assert not failures, "\n".join(failures)
