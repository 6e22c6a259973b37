"""Many lights against Cycles (issue 19): the Cornell box lit only by 400 point lights of
0.02 W (8 W in all) (tests/blender/many_light_scenes.py), at 256 x 256 with the default
settings and one bounce, against Cycles with max_bounces 1. Past 16 lights the plan keeps maps
only for the lights that matter alone (here none) and samples the rest from a light tree,
shadowed by rays, their bounce carried by the bounce points (csrc/rsm_many_lights.h). One
strong light among them is checked against its one-light render in the core
(tests/test_core_many_lights.py): the references' Cycles, without its light tree, picks it
once in 401 times and leaves 110 % noise at 256 samples.

The reference (256 samples) is noisy with 400 lights: its noise (two seeds, tests/figures.json's
reference_noise) is taken out of the error in quadrature, as the issue asks. Figures go to
stdout (pytest -s) and tests/out/figures.txt; the thresholds are the measured figures of
tests/figures.json plus their margins; the issue's target (|bias| <= 2 %, relative RMSE <= 10 %
with the reference's noise taken out) is asserted beside them (test_cycles_world's comparison).
"""

import pytest

from test_cycles_world import _compare

pytestmark = pytest.mark.blender

TARGET_BIAS, TARGET_REL_RMSE = 0.02, 0.10  # issue 19's "done when"


def test_many_lights_vs_cycles(blender, cycles_reference, rsm):
    """The image against Cycles at one bounce: relative RMSE, mean and the share of pixels off
    by more than 0.016 in display value; with the error without the bounce beside it."""
    _compare("many_lights_vs_cycles/cornell_many_400", blender, "cornell_many_400",
             cycles_reference, rsm, targets=(TARGET_BIAS, TARGET_REL_RMSE))
