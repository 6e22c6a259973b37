"""The render plan: only the effects a scene calls for are simulated, and skipping the rest
changes the image by no more than the plan's stated bound."""

import numpy as np
import pytest

from rsm_render import core
import core_scenes as cs

SETTINGS = {"width": 64, "height": 64, "aa_samples": 2}


def _pruned_bound(plan):
    """The radiance the bounces the plan skipped by its bound could have added, at most."""
    return sum(p["bounce_bound"] for p in plan if "its bounce adds at most" in p["reason"])


def test_the_plan_skips_what_cannot_matter():
    r = core.render(cs.many_lights_room(), SETTINGS)
    plan = r["plan"]
    for i in (2, 3):  # no power: nothing at all
        assert not plan[i]["direct"] and plan[i]["shadow_views"] == 0 and plan[i]["rsm_views"] == 0
        assert "no power" in plan[i]["reason"]
    # The spot outside pointing away: no direct light, no shadow map; its cone holds no
    # triangle, so its bounce is bounded by 0 and it gets no RSM.
    assert not plan[4]["direct"] and plan[4]["shadow_views"] == 0
    assert "reaches nothing the camera sees" in plan[4]["reason"]
    assert not plan[4]["gather"] and plan[4]["rsm_views"] == 0 and plan[4]["bounce_bound"] == 0
    # The faint light: direct light (cheap) but no RSM. Its bound, 2.0e-6, is the near one:
    # 2 layers x albedo 0.8 x the irradiance 5e-6 W/m^2 it gives the box top 0.4 m below it.
    assert plan[5]["direct"] and not plan[5]["gather"] and plan[5]["rsm_views"] == 0
    assert 0 < plan[5]["bounce_bound"] < core.DEFAULT_SETTINGS["prune_radiance"]
    assert "no RSM" in plan[5]["reason"]
    # Shadows off: direct light without a shadow map.
    assert plan[6]["direct"] and plan[6]["shadow_views"] == 0 and "shadows off" in plan[6]["reason"]
    # The spot that matters gets everything.
    assert plan[0]["direct"] and plan[0]["shadow_views"] == 1 and plan[0]["gather"]
    assert plan[0]["reason"] == ""
    # The point light behind the camera: its face toward the front wall sees nothing visible.
    assert plan[1]["direct"] and plan[1]["shadow_views"] == 5 and plan[1]["gather"]
    assert "1 of 6 shadow faces" in plan[1]["reason"]
    assert not r["stats"]["plan_emission"] and not r["stats"]["plan_background"]


def test_pruning_changes_the_image_by_no_more_than_its_bound():
    sc = cs.many_lights_room()
    # Exact: every texel gathered, and every texel's segment traced for its visibility.
    exact = dict(SETTINGS, brute_force=1, map_size=32, interpolation=0, aa_samples=1,
                 visibility=2)
    planned = core.render(sc, exact)
    forced = core.render(sc, dict(exact, force_all=1))
    # Counters of the work done, not timing: fewer faces rasterized and texels gathered.
    assert planned["stats"]["faces_rendered"] < forced["stats"]["faces_rendered"]
    assert planned["stats"]["gather_samples"] < forced["stats"]["gather_samples"]
    # With the exact (brute-force) gather, the only difference is the skipped bounces, each
    # bounded by its plan entry.
    bound = _pruned_bound(planned["plan"])
    assert bound > 0
    diff = np.abs(planned["combined"][..., :3] - forced["combined"][..., :3])
    # The faint light's bounce stays under its bound (the test prints both).
    print("pruned bounce: largest change", float(diff.max()), "bound", bound)
    assert diff.max() <= bound
    assert np.array_equal(planned["direct"], forced["direct"])


def test_pruning_with_the_sampled_gather_stays_within_noise_of_the_bound():
    sc = cs.many_lights_room()
    planned = core.render(sc, SETTINGS)
    forced = core.render(sc, dict(SETTINGS, force_all=1))
    assert planned["stats"]["gather_samples"] < forced["stats"]["gather_samples"]
    bound = _pruned_bound(planned["plan"])
    diff = np.abs(planned["combined"][..., :3] - forced["combined"][..., :3])
    # The sampled estimate matches the exact sum in the mean; the bound holds for the mean.
    assert diff.mean() <= bound
    assert np.array_equal(planned["direct"], forced["direct"])


def test_black_bounce_surfaces_get_no_gather():
    sc = cs.cornell_box()
    sc["mat_albedo"] = np.full((3, 3), 1e-6, dtype=np.float32)
    r = core.render(sc, SETTINGS)
    # Decided before any map is made: no RSM, no gather.
    assert r["plan"][0]["rsm_views"] == 0 and not r["plan"][0]["gather"]
    assert "no RSM" in r["plan"][0]["reason"]
    assert r["stats"]["gather_samples"] == 0 and not r["stats"]["plan_interpolation"]


def test_indirect_off_means_no_rsm_at_all():
    r = core.render(cs.many_lights_room(), dict(SETTINGS, indirect=0))
    assert all(p["rsm_views"] == 0 for p in r["plan"])
    assert r["stats"]["gather_samples"] == 0


def test_emission_and_world_only_when_present():
    sc = cs.cornell_box()
    assert not core.render(sc, SETTINGS)["stats"]["plan_emission"]
    sc["mat_emission"] = np.array([[0, 0, 0], [2.0, 0, 0], [0, 0, 0]], dtype=np.float32)
    sc["background"] = (0.1, 0.2, 0.3)
    r = core.render(sc, SETTINGS)
    assert r["stats"]["plan_emission"]
    # The room is closed, so the camera sees no background; the plan still adds it where seen.
    assert r["stats"]["plan_background"]
    assert r["emission"][..., 0].max() == pytest.approx(2.0)


@pytest.mark.parametrize("width, height, step, used", [
    (64, 64, 4, 4), (960, 16, 4, 4), (1920, 8, 4, 8), (8, 1920, 4, 8), (1280, 8, 4, 5),
    (3840, 8, 4, 16), (1920, 8, 1, 1), (3840, 8, 64, 256)])
def test_the_grid_is_as_dense_in_the_scene_as_at_960_pixels(width, height, step, used):
    # interp_step is the spacing up to 960 pixels on the longer side; a larger image's grid
    # is spaced in proportion (rounded), and a spacing of 1 (no grid) stays so.
    r = core.render(cs.cornell_box(), dict(SETTINGS, width=width, height=height, aa_samples=1,
                                           interp_step=step, samples=16))
    assert r["stats"]["plan_grid_step"] == used
    assert r["stats"]["plan_interpolation"] == (used > 1)
    assert np.isfinite(r["combined"]).all() and r["indirect"].max() > 0.0


def test_no_grid_without_interpolation():
    r = core.render(cs.cornell_box(), dict(SETTINGS, width=1920, height=8, aa_samples=1,
                                           samples=16, interpolation=0))
    assert r["stats"]["plan_grid_step"] == 1 and not r["stats"]["plan_interpolation"]
    assert r["stats"]["interpolated_share"] == 0.0


def test_a_wider_grid_gathers_fewer_nodes():
    # At 1920 pixels the default spacing 4 is used as 8: a quarter of the nodes of spacing 4
    # (interp_step 2 there), beside the pixels gathered in full where the nodes disagree. The
    # evaluations measured 0.70 of spacing 4's.
    base = dict(SETTINGS, width=1920, height=540, aa_samples=1, samples=16, map_size=64)
    wide = core.render(cs.cornell_box(), dict(base, interp_step=4))["stats"]
    fine = core.render(cs.cornell_box(), dict(base, interp_step=2))["stats"]
    assert (wide["plan_grid_step"], fine["plan_grid_step"]) == (8, 4)
    assert wide["gather_samples"] < 0.8 * fine["gather_samples"]
