"""The bounce of the world's and the emitters' light, in the C core alone: pass 0 of the bounce
points (csrc/rsm_bounces.h) against an exact integral, how the passes count Cycles' diffuse
bounces, the plan that leaves the points out where that bounce cannot change a pixel, and the
same pixels for any thread count."""

import math

import numpy as np
import pytest

from rsm_render import core
import core_scenes as cs
import figure_table

SMALL = {"width": 32, "height": 32, "aa_samples": 4}
WHITE_SKY = (1.0, 1.0, 1.0)
FLOOR_HALF, ROOF_HALF, ROOF_HEIGHT = 3.0, 1.0, 1.5
FLOOR_ALBEDO, ROOF_ALBEDO = 0.8, 0.5


def floor_and_roof(world=WHITE_SKY, floor_albedo=FLOOR_ALBEDO, roof_albedo=ROOF_ALBEDO):
    """A 6 m floor at z = 0 under a 2 m square roof 1.5 m above its centre, facing down; an
    orthographic camera between them looks up at a 10 cm patch of the roof's underside."""
    b = cs.SceneBuilder()
    f = b.material((floor_albedo,) * 3)
    r = b.material((roof_albedo,) * 3)
    b.quad((-FLOOR_HALF, -FLOOR_HALF, 0), (2 * FLOOR_HALF, 0, 0), (0, 2 * FLOOR_HALF, 0), f)
    b.quad((-ROOF_HALF, -ROOF_HALF, ROOF_HEIGHT), (0, 2 * ROOF_HALF, 0), (2 * ROOF_HALF, 0, 0), r)
    sc = b.scene(cs.orthographic((0, 0, 0.3), (0, 0, ROOF_HEIGHT), 0.05, clip=(0.01, 10.0)))
    sc["world"] = world
    return sc


def _rect_factor(a, b, h):
    """Form factor from a point to a parallel a x b rectangle at height h with a corner above
    it; odd in a and in b, so that signed sums give any rectangle."""
    A, B = a / h, b / h
    kA, kB = np.sqrt(1 + A * A), np.sqrt(1 + B * B)
    return (A / kA * np.arctan(B / kA) + B / kB * np.arctan(A / kB)) / (2 * math.pi)


def exact_roof_bounce(n=1200):
    """The roof's underside centre, lit by the floor once: E = integral of the floor's exitance
    rho_f pi L (1 - F_roof(x)) (the sky it sees, less the roof's form factor) times
    cos cos / (pi d^2) = h^2 / (pi d^4) over the floor (midpoint rule, n x n), reflected as
    rho_roof / pi of it."""
    s = ROOF_HALF
    x = (np.arange(n) + 0.5) / n * 2 * FLOOR_HALF - FLOOR_HALF
    X, Y = np.meshgrid(x, x, indexing="ij")
    # The four corner rectangles of the roof seen from (X, Y): extents s - X, s + X, s - Y, s + Y.
    f_roof = (_rect_factor(s - X, s - Y, ROOF_HEIGHT) + _rect_factor(s + X, s - Y, ROOF_HEIGHT)
              + _rect_factor(s - X, s + Y, ROOF_HEIGHT) + _rect_factor(s + X, s + Y, ROOF_HEIGHT))
    exitance = FLOOR_ALBEDO * math.pi * (1.0 - f_roof)
    d2 = X * X + Y * Y + ROOF_HEIGHT ** 2
    dA = (2 * FLOOR_HALF / n) ** 2
    E = float(np.sum(exitance * ROOF_HEIGHT ** 2 / (math.pi * d2 * d2)) * dA)
    return ROOF_ALBEDO / math.pi * E


def test_world_bounce_off_a_floor_onto_a_roof_is_the_exact_integral():
    """One bounce: the floor, lit by the sky it sees (less the roof's shadow), lights the roof's
    underside through the points of pass 0 alone. Its Diffuse Indirect against the exact
    integral; the direct light is untouched by the bounce (the same as without it)."""
    exact = exact_roof_bounce()
    r = core.render(floor_and_roof(), dict(SMALL, bounces=1))
    assert r["stats"]["bounce_world"] and r["stats"]["bounces"] == 1, r["stats"]["bounce_reason"]
    assert r["stats"]["bounce_rays"] > 0
    got = float(r["indirect"][..., 0].mean())
    ratio = got / exact
    print(f"roof underside: indirect {got:.5f}, exact {exact:.5f}, ratio {ratio:.4f};",
          r["stats"]["bounce_reason"])
    msg = figure_table.check("core/world_bounce_roof", "indirect_over_exact", "core", ratio,
                             bound="both")
    assert not msg, msg
    direct_only = core.render(floor_and_roof(), dict(SMALL, indirect=0))
    assert direct_only["stats"]["bounce_points"] == 0 and not direct_only["indirect"].any()
    np.testing.assert_array_equal(r["direct"], direct_only["direct"])


def test_world_bounces_count_as_cycles_diffuse_bounces():
    """Bounces B carry the world's light through passes 0 to B - 1: each more adds light (the
    floor and the roof light each other), less than the first. The second reaches the roof's
    underside only from the sky it sees itself (beyond the floor's edge: little), back off
    the floor; the third goes floor, roof, floor, so it is the larger, and both are under
    the two albedos times the first."""
    means = []
    for bounces in (1, 2, 3):
        r = core.render(floor_and_roof(), dict(SMALL, bounces=bounces))
        assert r["stats"]["bounces"] == bounces, r["stats"]["bounce_reason"]
        means.append(float(r["indirect"][..., 0].mean()))
    steps = np.diff([0.0] + means)
    print("roof indirect by bounces:", means, "increments:", steps)
    assert (steps > 0).all()
    assert (steps[1:] < FLOOR_ALBEDO * ROOF_ALBEDO * steps[0]).all()
    assert steps[1] < steps[2]


def test_a_world_whose_bounce_cannot_show_places_no_points():
    """Dark surfaces (albedo 0.1) under a dim sky: its direct light shows (0.1 x 1e-3 above the
    display step), its bounce cannot (albedo_max x 2 x that is under it): no points, and the
    image is the one without indirect light, pixel for pixel."""
    sc = floor_and_roof(world=(1e-3,) * 3, floor_albedo=0.1, roof_albedo=0.1)
    r = core.render(sc, dict(SMALL, bounces=4))
    assert r["stats"]["plan_world"] and not r["stats"]["bounce_world"]
    assert r["stats"]["bounce_points"] == 0 and r["stats"]["bounce_rays"] == 0
    assert "under the display step" in r["stats"]["bounce_reason"], r["stats"]["bounce_reason"]
    plain = core.render(sc, dict(SMALL, bounces=4, indirect=0))
    for plane in ("combined", "direct", "indirect"):
        assert np.array_equal(r[plane], plain[plane]), plane


def emitter_room():
    """The Cornell box without lamps, lit by an emissive quad under its ceiling."""
    sc = cs.cornell_box("spot")
    b = cs.SceneBuilder()
    lamp = b.material((0.0, 0.0, 0.0), emission=(8.0, 7.0, 5.0))
    b.quad((-0.2, -0.2, 1.95), (0, 0.4, 0), (0.4, 0, 0), lamp)
    extra = b.scene(sc["camera"])
    n_v, n_m = len(sc["positions"]), len(sc["mat_albedo"])
    out = dict(sc)
    for key in ("positions", "normals"):
        out[key] = np.concatenate([sc[key], extra[key]])
    out["triangles"] = np.concatenate([sc["triangles"], extra["triangles"] + n_v])
    out["tri_material"] = np.concatenate([sc["tri_material"], extra["tri_material"] + n_m])
    for key in ("mat_albedo", "mat_emission"):
        out[key] = np.concatenate([sc[key], extra[key]])
    out["lights"] = np.zeros((0, len(core.LIGHT_COLUMNS)), dtype=np.float32)
    return out


def test_emitter_light_bounces_into_diffuse_indirect():
    """A room lit only by an emissive quad: its bounce is in Diffuse Indirect (the room's walls
    light each other), the direct light and the emission are the same as without it."""
    sc = emitter_room()
    r = core.render(sc, dict(SMALL, bounces=1))
    plain = core.render(sc, dict(SMALL, indirect=0))
    st = r["stats"]
    assert st["bounce_emitters"] and not st["bounce_world"], st["bounce_reason"]
    assert "the emitters' light" in st["bounce_reason"]
    share = float(r["indirect"].mean() / r["direct"].mean())
    print(f"emitter room: indirect / direct {share:.3f};", st["bounce_reason"])
    assert 0.1 < share < 1.0
    for plane in ("direct", "emission"):
        np.testing.assert_array_equal(r[plane], plain[plane])


@pytest.mark.parametrize("bounces", [1, 3])
def test_world_and_emitter_bounces_are_the_same_for_any_thread_count(bounces):
    # A box open to a blue sky and lit by a sun; the emitter room.
    sky = dict(cs.cornell_box("sun", ceiling=False), world=(0.3, 0.5, 0.9))
    settings = dict(SMALL, width=40, height=32, bounces=bounces)
    images = [core.render(sky, dict(settings, threads=t)) for t in (1, 2, 3)]
    images += [core.render(emitter_room(), dict(settings, threads=t)) for t in (1, 3)]
    assert images[0]["stats"]["bounce_world"] and images[3]["stats"]["bounce_emitters"]
    for a, b in ((0, 1), (0, 2), (3, 4)):
        for plane in ("combined", "direct", "indirect"):
            assert np.array_equal(images[a][plane], images[b][plane]), (a, b, plane)
