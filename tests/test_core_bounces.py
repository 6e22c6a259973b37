"""Diffuse bounces after the first, in the C core alone: energy in a closed box, and the plan
that stops where a further bounce cannot change a pixel."""

import numpy as np
import pytest

from rsm_render import core
import core_scenes as cs
import figure_table

RHO, POWER = 0.7, 100.0
# Six orthographic cameras inside the 2 x 2 x 2 m box, each facing one wall and seeing all of
# it, so that the mean of each image is its wall's mean over area.
WALL_CAMERAS = [((0, 0, 1.5), (0, 0, 0), (0, 1, 0)), ((0, 0, 0.5), (0, 0, 2), (0, 1, 0)),
                ((0, 0.5, 1), (0, -1, 1), (0, 0, 1)), ((0, -0.5, 1), (0, 1, 1), (0, 0, 1)),
                ((0.5, 0, 1), (-1, 0, 1), (0, 0, 1)), ((-0.5, 0, 1), (1, 0, 1), (0, 0, 1))]


def closed_box(camera, albedo=RHO):
    b = cs.SceneBuilder()
    m = b.material((albedo,) * 3)
    b.box((-1, -1, 0), (1, 1, 2), m, subdivide=2)
    b.light(core.LIGHT_POINT, (POWER,) * 3, position=(0.3, -0.2, 1.2))
    return b.scene(camera)


def box_mean_indirect(bounces):
    """The indirect radiance averaged over the box's walls (all of area 4), and the stats."""
    means = []
    for eye, target, up in WALL_CAMERAS:
        cam = cs.orthographic(eye, target, 1.0, clip=(0.01, 10.0), up=up)
        r = core.render(closed_box(cam), {"width": 48, "height": 48, "aa_samples": 1,
                                          "bounces": bounces})
        assert np.isfinite(r["indirect"]).all()
        means.append(float(r["indirect"].mean()))
    return float(np.mean(means)), r["stats"]


@pytest.mark.parametrize("bounces", [2, 4])
def test_each_bounce_in_a_closed_box_holds_albedo_times_the_one_before(bounces):
    # Every watt a closed box's walls reflect lands on its walls again: bounce j leaves the
    # walls with a mean irradiance of rho^j P / A (A = 24 m^2), whatever their shape. So the
    # indirect radiance averaged over the walls, rho/pi x the irradiance of bounces 1 to B,
    # has an exact value; it is asserted against the table, with the first bounce alone (the
    # RSMs') for scale.
    got, stats = box_mean_indirect(bounces)
    assert stats["bounces"] == bounces, stats["bounce_reason"]
    exact = RHO / np.pi * POWER / 24.0 * sum(RHO ** j for j in range(1, bounces + 1))
    ratio = got / exact
    print(f"{bounces} bounces: wall mean {got:.5f}, exact {exact:.5f}, ratio {ratio:.4f};",
          stats["bounce_reason"])
    msg = figure_table.check(f"core/closed_box_energy/{bounces}", "mean_over_exact", "core", ratio)
    assert not msg, msg


def test_bounces_add_light_that_shrinks_by_the_albedo():
    # Each further bounce adds less than the one before (rho = 0.7 < 1), and never takes light
    # away; the increments fall roughly by the albedo.
    means = [box_mean_indirect(b)[0] for b in (1, 2, 3, 4)]
    steps = np.diff([0.0] + means)
    print("wall mean per bounce count:", means, "increments:", steps)
    assert (steps > 0).all()
    assert (steps[1:] < steps[:-1]).all()
    assert all(0.5 * RHO < s1 / s0 < 1.0 for s0, s1 in zip(steps[1:], steps[2:]))


def sun_scene(with_box):
    b = cs.SceneBuilder()
    m = b.material((0.8, 0.8, 0.8))
    b.quad((-2, -2, 0), (4, 0, 0), (0, 4, 0), m)
    if with_box:
        b.box((-0.3, -0.3, 0.0), (0.3, 0.3, 0.6), m)
    b.light(core.LIGHT_SUN, (3.0,) * 3, matrix=cs.look_at((2, -1, 4), (0, 0, 0)))
    return b.scene(cs.perspective((2.5, -2.5, 1.8), (0, 0, 0.2)))


def test_a_plane_under_the_sun_stops_after_one_bounce():
    # A lone plane cannot light itself: its points gather nothing, the second bounce's bound is
    # 0, and the image is the one-bounce image, pixel for pixel. A box on it changes that: its
    # sides see the floor and the floor sees them.
    settings = {"width": 48, "height": 48}
    one = core.render(sun_scene(False), dict(settings, bounces=1))
    four = core.render(sun_scene(False), dict(settings, bounces=4))
    print("plane:", four["stats"]["bounce_reason"])
    assert four["stats"]["bounces"] == 1 and four["stats"]["bounce_points"] == 0
    np.testing.assert_array_equal(four["combined"], one["combined"])
    boxed = core.render(sun_scene(True), dict(settings, bounces=4))
    print("plane and box:", boxed["stats"]["bounce_reason"])
    assert boxed["stats"]["bounces"] > 1


def test_dark_walls_stop_after_one_bounce():
    # Albedo 0.01: the points carry the first bounce, but what they would add, at most
    # albedo/pi x 2 x their brightest exitance, is under the display step, so the image is the
    # one-bounce image, pixel for pixel.
    cam = cs.perspective((0.0, -0.9, 1.0), (0, 1, 1), fov_deg=80.0)
    one = core.render(closed_box(cam, albedo=0.01), {"width": 32, "height": 32, "bounces": 1})
    four = core.render(closed_box(cam, albedo=0.01), {"width": 32, "height": 32, "bounces": 4})
    print(four["stats"]["bounce_reason"])
    assert four["stats"]["bounces"] == 1 and four["stats"]["bounce_points"] == 0
    assert "bounce 2 could add at most" in four["stats"]["bounce_reason"]
    assert "display step" in four["stats"]["bounce_reason"]
    np.testing.assert_array_equal(four["combined"], one["combined"])
