"""Lights that closed surfaces hide from the view cost nothing: the plan proves from the
triangles that no segment from the light reaches what the camera sees (rsm_occluders.h) and gives
it no direct light, no shadow map and, when the view's room is closed on every side, no RSM and
no gather. Leaving such a light out must give the pixels of the scene without it, every plane,
and a light that can shine in must not be left out."""

import numpy as np
import pytest

from rsm_render import core
import core_scenes as cs

SETTINGS = {"width": 48, "height": 48, "aa_samples": 2}
PLANES = ("combined", "direct", "indirect", "shadow", "albedo", "normal", "depth")


def spot_above(x=0.0, y=0.0, z=2.5, power=300.0):
    """A wide spot above the Cornell box's ceiling, pointing down."""
    return core.light_row(core.LIGHT_SPOT, (power,) * 3, position=(x, y, z),
                          spot_size=np.radians(100.0), spot_blend=0.2, radius=0.0)


def render(sc, **settings):
    return core.render(sc, dict(SETTINGS, **settings))


def assert_same_pixels(a, b):
    for k in PLANES:
        assert np.array_equal(a[k], b[k]), k


def assert_skipped(entry, bounce=True):
    """The plan left out the light's direct light and shadow map (and its RSM and gather)."""
    assert not entry["direct"] and entry["shadow_views"] == 0, entry
    assert "hidden by closed surfaces" in entry["reason"], entry["reason"]
    if bounce:
        assert entry["rsm_views"] == 0 and not entry["gather"], entry
        assert "no RSM, no gather" in entry["reason"], entry["reason"]


@pytest.mark.parametrize("bounces", [1, 4])
@pytest.mark.parametrize("light", [
    spot_above(),
    spot_above(x=1.5),  # beside the room too: hidden by the ceiling and the right wall
    core.light_row(core.LIGHT_POINT, (300.0,) * 3, position=(0.2, 0.3, 2.4), radius=0.1),
    core.light_row(core.LIGHT_AREA, (300.0,) * 3, position=(0.0, 0.0, 2.3), size_x=0.8,
                   size_y=0.5),
    # a sun over the closed room, low enough to come in through the right and front walls if
    # they had holes; with a soft shadow (0.1 rad)
    core.light_row(core.LIGHT_SUN, (3.0,) * 3, matrix=cs.look_at((1.5, -1.0, 2.0), (0, 0, 0)),
                   radius=0.1),
], ids=["spot", "spot-beside", "point-radius", "area", "sun"])
def test_a_light_above_the_closed_ceiling_changes_nothing(light, bounces):
    box = cs.cornell_box()
    alone = render(box, bounces=bounces)
    both = render(cs.with_lights(box, light), bounces=bounces)
    assert_skipped(both["plan"][1])
    assert both["plan"][0]["direct"] and both["plan"][0]["gather"]
    assert both["stats"]["faces_rendered"] == alone["stats"]["faces_rendered"]
    assert_same_pixels(both, alone)


def test_a_light_in_another_closed_room():
    # A second closed room beside the first, 0.2 m from its right wall, with a light inside.
    rooms = cs.with_box(cs.cornell_box(), (1.2, -1.0, 0.0), (3.2, 1.0, 2.0))
    lamp = core.light_row(core.LIGHT_POINT, (500.0,) * 3, position=(2.2, 0.0, 1.0))
    for bounces in (1, 4):
        alone = render(rooms, bounces=bounces)
        both = render(cs.with_lights(rooms, lamp), bounces=bounces)
        assert_skipped(both["plan"][1])
        assert_same_pixels(both, alone)


def test_a_light_shining_through_a_hole_in_the_ceiling_is_kept():
    # The ceiling as 4 x 4 cells; closed, a spot above it is hidden (the cells' shared edges
    # close it) ...
    lamp = spot_above(x=0.25, y=0.25, power=3000.0)
    closed = cs.cornell_box(ceiling_cells=(4, None))
    r = render(cs.with_lights(closed, lamp))
    assert_skipped(r["plan"][1])
    assert_same_pixels(r, render(closed))
    # ... with the cell under it left out, it lights the room through the hole: a rule that
    # skipped it would leave the image of the room without it, which this tells apart.
    holed = cs.cornell_box(ceiling_cells=(4, (2, 2)))
    alone = render(holed)
    lit = render(cs.with_lights(holed, lamp))
    entry = lit["plan"][1]
    assert entry["direct"] and entry["shadow_views"] > 0 and entry["gather"], entry
    assert "hidden" not in entry["reason"]
    gain = lit["combined"][..., :3].mean() - alone["combined"][..., :3].mean()
    print("mean radiance the hole lets in:", gain, "of", lit["combined"][..., :3].mean())
    assert gain > 0 and not np.array_equal(lit["direct"], alone["direct"])


def test_the_bounce_is_kept_when_the_room_is_not_closed_on_every_side():
    # A hole in the floor: the spot above the ceiling lights nothing the camera sees directly,
    # but its light could come back in through the floor after bouncing outside.
    box = cs.cornell_box()
    floor = [t for t in range(len(box["triangles"]))
             if np.all(box["positions"][box["triangles"][t]][:, 2] == 0.0)][:2]
    assert len(floor) == 2
    keep = np.setdiff1d(np.arange(len(box["triangles"])), floor)
    open_floor = dict(box, triangles=box["triangles"][keep], tri_material=box["tri_material"][keep])
    r = render(cs.with_lights(open_floor, spot_above()), bounces=4)
    entry = r["plan"][1]
    assert_skipped(entry, bounce=False)
    assert entry["gather"] and "not closed on every side: RSM kept" in entry["reason"]


def test_without_bounce_visibility_the_bounce_is_kept():
    # visibility 0 gathers the bounce through walls (the paper's leak): the plan keeps it.
    r = render(cs.with_lights(cs.cornell_box(), spot_above()), visibility=0)
    entry = r["plan"][1]
    assert_skipped(entry, bounce=False)
    assert entry["gather"] and "bounce visibility off" in entry["reason"]


def test_a_light_inside_the_room_or_with_a_way_in_is_never_hidden():
    box = cs.cornell_box()
    inside = core.light_row(core.LIGHT_POINT, (50.0,) * 3, position=(0.3, 0.3, 1.5))
    # an area light straddling the ceiling's plane: part of it is inside the room
    straddling = core.light_row(core.LIGHT_AREA, (50.0,) * 3,
                                matrix=cs.look_at((0.0, 0.3, 2.0), (0.0, 1.0, 2.0)),
                                size_x=0.4, size_y=0.4)
    # a sun with the ceiling taken away
    sun_open = cs.cornell_box(light="sun", ceiling=False)
    for sc in (cs.with_lights(box, inside), cs.with_lights(box, straddling), sun_open):
        plan = render(sc)["plan"]
        assert all("hidden" not in p["reason"] for p in plan), plan
        assert plan[-1]["direct"]


def test_a_light_with_shadows_off_shines_through_the_ceiling():
    # Cast Shadow off: its light passes through surfaces, so the ceiling hides nothing.
    box = cs.cornell_box()
    r = render(cs.with_lights(box, spot_above(power=1000.0)))
    assert_skipped(r["plan"][1])
    row = spot_above(power=1000.0)
    row[core.LIGHT_COLUMNS.index("use_shadow")] = 0.0
    r = render(cs.with_lights(box, row))
    entry = r["plan"][1]
    assert entry["direct"] and "hidden" not in entry["reason"], entry
    assert r["combined"][..., :3].mean() > render(box)["combined"][..., :3].mean()


def test_seen_from_outside_the_closed_box_its_own_light_is_hidden():
    # The camera outside, in front of the closed box: the spot inside lights none of the outer
    # faces it sees, so it gets no direct light; the region around the view (in front of the
    # box) is open toward the camera, so its bounce is kept. A lamp on the camera's side lights
    # the front wall.
    box = cs.cornell_box()
    box["camera"] = cs.perspective((0.3, -3.5, 1.2), (0.0, 0.0, 1.0), fov_deg=40.0)
    entry = render(box)["plan"][0]
    assert_skipped(entry, bounce=False)
    assert entry["gather"] and "not closed on every side: RSM kept" in entry["reason"]
    outside = core.light_row(core.LIGHT_POINT, (300.0,) * 3, position=(0.0, -2.0, 1.0))
    r = render(cs.with_lights(box, outside))
    assert r["plan"][1]["direct"] and "hidden" not in r["plan"][1]["reason"]
    assert r["direct"].max() > 0


def test_force_all_renders_the_hidden_light():
    r = render(cs.with_lights(cs.cornell_box(), spot_above()), force_all=1)
    entry = r["plan"][1]
    assert entry["direct"] and entry["shadow_views"] > 0 and entry["gather"]
