"""The Sky Texture node's Nishita sky against Cycles (tests/blender/sky_scenes.py): Suzanne on
a plane under the sky and its sun, direct light only (Cycles with max_bounces 0) and with one
bounce, under the sky without its sun disc, and under a Preetham sky. The sky is the core's map
of it (csrc/rsm_sky.c), its sun found in the map and traced per pixel (csrc/rsm_world.h), the
rest importance-sampled; the camera sees the map.

Blender 4.5 renders them at 256 x 256, Blender 3.4 at 128 x 128, as the other world-lit scenes
(blender_harness.SCENE_RES). The thresholds are the measured figures of tests/figures.json plus
their margins, and the issue's target (|bias| <= 1 %, relative RMSE <= 5 % with the reference's
noise taken out) is asserted beside them (test_cycles_world._compare)."""

import pytest

from test_cycles_world import _compare

pytestmark = pytest.mark.blender


@pytest.mark.parametrize("scene", ["sky_suzanne", "sky_suzanne_no_sun", "sky_suzanne_preetham"])
def test_sky_vs_cycles(blender, scene, cycles_reference, rsm):
    """The sky's light (and its sun's, shadowed) against Cycles with max_bounces 0."""
    _compare(f"sky_vs_cycles/{scene}", blender, scene, cycles_reference, rsm)


def test_sky_bounce_vs_cycles(blender, cycles_reference, rsm):
    """The sky's and its sun's light and their bounce against Cycles with max_bounces 1."""
    _compare("sky_vs_cycles/sky_suzanne_1", blender, "sky_suzanne", cycles_reference, rsm)
