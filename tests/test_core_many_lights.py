"""Many lights (issue 19, csrc/rsm_many_lights.h): past 16 lights the plan keeps maps for the
few that matter alone and samples the rest from a light tree, shadowed by rays, their bounce
carried by the bounce points. Memory then follows the image, not the light count; the pixels
are the same for any thread count; a strong light among many weak ones renders exactly as it
does alone; odd lights (tiny, huge, coincident, on a wall) give finite, bounded light."""

import numpy as np
import pytest

from rsm_render import core
import core_scenes as cs

SETTINGS = {"width": 64, "height": 64, "aa_samples": 4}
# Over the floor's middle: the tall box's shadow falls in view.
STRONG = (100.0, (0.25, 0.2, 1.6))


def test_the_plan_and_the_stats_cover_every_light():
    r = core.render(cs.cornell_many(400), SETTINGS)
    st, plan = r["stats"], r["plan"]
    assert len(plan) == 400  # no longer cut at 64
    assert st["lights_by_ray"] == 400 and st["lights_mapped"] == 0
    assert st["lights_summary"] == "400 point lights: 0 mapped, 400 by ray"
    assert all(p["by_ray"] and p["direct"] and p["shadow_views"] == 0 and p["rsm_views"] == 0
               and "by ray" in p["reason"] for p in plan)
    assert st["faces_rendered"] == 0 and st["many_rays"] > 0
    assert st["bounce_points"] > 0 and "many lights" in st["bounce_reason"]


def test_a_strong_light_keeps_its_maps():
    r = core.render(cs.cornell_many(400, strong=STRONG), SETTINGS)
    st, plan = r["stats"], r["plan"]
    assert st["lights_summary"] == "401 point lights: 1 mapped, 400 by ray"
    assert not plan[0]["by_ray"] and plan[0]["shadow_views"] > 0 and plan[0]["gather"]
    assert all(p["by_ray"] for p in plan[1:])


def test_few_lights_are_not_sampled():
    """Up to 16 lights, every light keeps today's path, however weak."""
    r = core.render(cs.cornell_many(16), SETTINGS)
    assert r["stats"]["lights_by_ray"] == 0
    assert all(not p["by_ray"] and p["shadow_views"] > 0 for p in r["plan"])


def test_memory_is_bounded_for_any_number_of_lights():
    """10 000 lights at the default map sizes fit in 1 GiB (each with its own maps they would
    need some 600 GiB), and render."""
    sc = cs.cornell_many(10000)
    r = core.render(sc, dict(SETTINGS, memory_limit=2.0**30))
    assert r["stats"]["lights_by_ray"] == 10000
    assert np.isfinite(r["combined"]).all() and r["combined"][..., :3].mean() > 0
    # Forced to give every light its maps, the same render is refused.
    with pytest.raises(MemoryError, match="needs about"):
        core.render(sc, dict(SETTINGS, memory_limit=2.0**30, force_all=1))


def test_the_same_pixels_for_any_thread_count():
    sc = cs.cornell_many(400, strong=STRONG)
    images = [core.render(sc, dict(SETTINGS, threads=t))["combined"] for t in (1, 2, 3)]
    for img in images[1:]:
        assert np.array_equal(img, images[0])


def test_the_strong_light_renders_as_alone():
    """Its direct light (its hard shadow) and its bounce are the one-light render's: the render
    with the weak lights less the weak lights' own render is the strong light's alone."""
    both = core.render(cs.cornell_many(400, strong=STRONG), SETTINGS)
    weak = core.render(cs.cornell_many(400), SETTINGS)
    alone = cs.cornell_many(0, strong=STRONG)
    one = core.render(alone, SETTINGS)
    assert one["plan"][0]["shadow_views"] == both["plan"][0]["shadow_views"]
    assert one["plan"][0]["rsm_flux"] == both["plan"][0]["rsm_flux"]
    for plane in ("direct", "indirect", "shadow"):
        if plane == "shadow":  # the share of the mapped lights' light that is unshadowed
            assert np.array_equal(both["shadow"], one["shadow"])
            continue
        diff = both[plane] - weak[plane] - one[plane]
        scale = one[plane].mean()
        assert np.abs(diff).max() <= 1e-5 * scale + 1e-7, plane
    # And the shadow is there: dark pixels in the strong light's direct image.
    assert (one["shadow"] < 0.01).mean() > 0.02


@pytest.mark.parametrize("case", ["tiny", "huge", "coincident", "on_wall"])
def test_odd_lights_give_finite_bounded_light(case):
    base = cs.cornell_many(400)
    sc = dict(base)
    rows = base["lights"].copy()
    col = {name: i for i, name in enumerate(core.LIGHT_COLUMNS)}
    power = [col["power_r"], col["power_g"], col["power_b"]]
    pos = [col["pos_x"], col["pos_y"], col["pos_z"]]
    # Powers of two apart from the base's 0.02 W, so that every product scales exactly and the
    # same choices are made.
    if case == "tiny":
        rows[:, power] = 0.02 * 2.0**-64  # 1e-21 W
    elif case == "huge":
        rows[:, power] = 0.02 * 2.0**50  # 2e13 W
    elif case == "coincident":
        rows[:, pos] = (0.0, 0.3, 1.5)
    elif case == "on_wall":  # on the ceiling and the back wall: zero distance to a surface
        rows[::2, pos[2]] = 2.0
        rows[1::2, pos[1]] = 1.0
    sc["lights"] = rows
    r = core.render(sc, SETTINGS)
    img = r["combined"][..., :3]
    assert np.isfinite(img).all() and (img >= 0).all()
    ref = core.render(base, SETTINGS)
    if case in ("tiny", "huge"):
        # The direct light is linear in the power; the bounce too, on the whole (the bounce
        # points' own pruning is by radiance, so a pixel may differ), and the tiny lights'
        # bounce is below what a pixel shows: left out, as the plan says.
        k = 0.02 / float(rows[0, power[0]])
        np.testing.assert_allclose(r["direct"] * k, ref["direct"], rtol=1e-5, atol=1e-12)
        if case == "huge":
            assert abs(r["indirect"].mean() * k / ref["indirect"].mean() - 1.0) < 0.01
        else:
            assert r["indirect"].max() == 0.0 and "no light bounces" in r["stats"]["bounce_reason"]
    elif case == "coincident":
        # One light of their total power at that point (mapped: fewer than 17 lights).
        one = dict(base, lights=np.stack([core.light_row(core.LIGHT_POINT, (8.0,) * 3,
                                                         position=(0.0, 0.3, 1.5))]))
        d, d_ref = r["direct"], core.render(one, SETTINGS)["direct"]
        assert abs(d.mean() / d_ref.mean() - 1.0) < 0.01
    else:  # the pixels are bounded by what the lights' power can give
        assert img.mean() < 10.0 * ref["combined"][..., :3].mean()
