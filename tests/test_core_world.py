"""Light from a constant world: exact where nothing hides the sky, the analytic form factor
under a roof, left out by the plan for a black world and a closed room, and the same pixels
for any thread count."""

import math

import numpy as np
import pytest

from rsm_render import core
import core_scenes as cs

SMALL = {"width": 32, "height": 32, "aa_samples": 4}
WHITE_SKY = (1.0, 1.0, 1.0)


def _floor(albedo=0.8, roof=None):
    """A 20 m floor of albedo `albedo` at z = 0 and, optionally, a square roof of half-side
    `roof[0]` at height `roof[1]` above the origin that the camera does not see (it still
    blocks the sky); an orthographic camera looks straight down at the origin."""
    b = cs.SceneBuilder()
    floor = b.material((albedo,) * 3)
    b.quad((-10, -10, 0), (20, 0, 0), (0, 20, 0), floor)
    flags = [0]
    if roof is not None:
        s, h = roof
        b.quad((-s, -s, h), (2 * s, 0, 0), (0, 2 * s, 0), b.material((0.5, 0.5, 0.5)))
        flags.append(core.MAT_CAMERA_HIDDEN)
    sc = b.scene(cs.orthographic((0, 0, 5), (0, 0, 0), 0.05, clip=(0.1, 10.0)))
    sc["mat_flags"] = np.array(flags, dtype=np.int32)
    sc["world"] = WHITE_SKY
    return sc


def _square_form_factor(half_side, height):
    """Form factor from a point to a parallel square centred above it: four corner-aligned
    rectangles (the textbook differential-area-to-rectangle factor)."""
    a = half_side / height
    k = math.sqrt(1.0 + a * a)
    return 4.0 * (2.0 * a / k * math.atan(a / k)) / (2.0 * math.pi)


def test_open_sky_is_exact():
    """A floor that sees the whole sky: rho L in Diffuse Direct at every pixel (a rotated
    cosine-weighted lattice loses no direction), Diffuse Indirect untouched."""
    sc = _floor(albedo=0.6)
    for settings in (SMALL, dict(SMALL, interpolation=0), dict(SMALL, world_samples=1)):
        r = core.render(sc, settings)
        assert r["stats"]["plan_world"], r["stats"]["world_reason"]
        np.testing.assert_allclose(r["direct"], 0.6, rtol=1e-5)
        np.testing.assert_allclose(r["combined"][..., :3], 0.6, rtol=1e-5)
        assert not r["indirect"].any()


def test_roof_blocks_the_sky_by_its_form_factor():
    """Under a square roof the floor's irradiance is pi L (1 - F), F the roof's form factor;
    the camera sees a 10 cm patch around the roof's centre."""
    half_side, height = 1.0, 1.5
    expected = 0.8 * (1.0 - _square_form_factor(half_side, height))
    r = core.render(_floor(roof=(half_side, height)),
                    dict(SMALL, world_samples=4096, interpolation=0))
    got = float(r["direct"][..., 0].mean())
    print(f"roof: {got:.5f} expected {expected:.5f}")
    assert got == pytest.approx(expected, rel=2e-3)
    assert r["stats"]["world_rays"] > 0


def test_black_world_is_left_out_and_changes_nothing():
    sc = cs.cornell_box("spot", ceiling=False)
    plain = core.render(sc, SMALL)
    sc_black = dict(sc, world=(0.0, 0.0, 0.0))
    black = core.render(sc_black, SMALL)
    assert not black["stats"]["plan_world"]
    assert "black" in black["stats"]["world_reason"]
    assert black["stats"]["world_rays"] == 0
    for plane in ("combined", "direct", "indirect", "shadow"):
        assert np.array_equal(plain[plane], black[plane]), plane


def test_faint_world_is_left_out():
    sc = dict(_floor(), world=(1e-6, 1e-6, 1e-6))
    r = core.render(sc, SMALL)
    assert not r["stats"]["plan_world"] and "below" in r["stats"]["world_reason"]
    assert not r["direct"].any()
    forced = core.render(sc, dict(SMALL, force_all=1))
    assert forced["stats"]["plan_world"]
    assert 0 < float(forced["direct"].max()) <= core.DEFAULT_SETTINGS["prune_radiance"]


def test_closed_room_sees_no_world():
    """The Cornell box with its ceiling: no node of the grid sees the sky; the pixels are left
    out, and the image is the one without a world."""
    sc = cs.cornell_box("spot")
    plain = core.render(sc, SMALL)
    r = core.render(dict(sc, world=WHITE_SKY), SMALL)
    assert not r["stats"]["plan_world"]
    assert "closed room" in r["stats"]["world_reason"]
    assert np.array_equal(plain["combined"], r["combined"])
    # Forced, every pixel is traced in full, and none sees the sky either.
    forced = core.render(dict(sc, world=WHITE_SKY), dict(SMALL, force_all=1))
    assert forced["stats"]["plan_world"]
    assert np.array_equal(plain["direct"], forced["direct"])


def test_world_light_is_the_same_for_any_thread_count():
    sc = dict(cs.cornell_box("sun", ceiling=False), world=(0.3, 0.5, 0.9))
    images = [core.render(sc, dict(SMALL, width=48, height=40, threads=t)) for t in (1, 2, 3)]
    assert images[0]["stats"]["plan_world"]
    for other in images[1:]:
        for plane in ("combined", "direct", "indirect"):
            assert np.array_equal(images[0][plane], other[plane]), plane


def test_world_goes_to_diffuse_direct_in_colour():
    """A blue sky on a white floor: the floor is blue, in Diffuse Direct only."""
    sc = dict(_floor(albedo=0.5), world=(0.1, 0.2, 0.4))
    r = core.render(sc, SMALL)
    np.testing.assert_allclose(r["direct"][4, 4], (0.05, 0.1, 0.2), rtol=1e-5)
    assert not r["emission"].any()
