"""Emissive surfaces as lights: a square emitter over a floor against its form factor, far and
1 cm away; both sides emit, as in Cycles; a large dim and a small bright emitter together;
the plan leaves out what cannot change a pixel; Emission still shows the emitter; the same
pixels for any thread count."""

import numpy as np
import pytest

from rsm_render import core
import core_scenes as cs
from test_core_world import SMALL, _square_form_factor


def _floor_under(emitters, albedo=0.8, half_width=0.002):
    """A 20 m floor at z = 0 and square emitters (centre_xy, half-side, height, radiance RGB,
    facing 'down' or 'up') that the camera does not see; an orthographic camera looks down at
    a patch `half_width` wide around the origin."""
    b = cs.SceneBuilder()
    floor = b.material((albedo,) * 3)
    b.quad((-10, -10, 0), (20, 0, 0), (0, 20, 0), floor)
    flags = [0]
    for (cx, cy), s, h, radiance, facing in emitters:
        m = b.material((0.0, 0.0, 0.0), radiance)
        flags.append(core.MAT_CAMERA_HIDDEN)
        if facing == "down":
            b.quad((cx - s, cy - s, h), (0, 2 * s, 0), (2 * s, 0, 0), m)
        else:
            b.quad((cx - s, cy - s, h), (2 * s, 0, 0), (0, 2 * s, 0), m)
    sc = b.scene(cs.orthographic((0, 0, 5), (0, 0, 0), half_width, clip=(0.1, 10.0)))
    sc["mat_flags"] = np.array(flags, dtype=np.int32)
    return sc


@pytest.mark.parametrize("height", [1.5, 0.01])
def test_square_emitter_by_its_form_factor(height):
    """E = pi L F: 1.5 m away, and 1 cm away (where sampling by area would give 1/d^2 spikes;
    by solid angle it does not)."""
    sc = _floor_under([((0, 0), 1.0, height, (5.0, 4.0, 3.0), "down")])
    r = core.render(sc, dict(SMALL, emitter_samples=64))
    assert r["stats"]["plan_emitters"], r["stats"]["emit_reason"]
    got = r["direct"].reshape(-1, 3).mean(axis=0)
    expected = 0.8 * _square_form_factor(1.0, height) * np.array([5.0, 4.0, 3.0])
    noise = float(r["direct"][..., 0].std() / r["direct"][..., 0].mean())
    print(f"emitter at {height} m: {got} expected {expected}, pixel noise {noise:.4f}")
    np.testing.assert_allclose(got, expected, rtol=2e-3)
    assert noise < 0.02
    assert r["stats"]["emitter_rays"] > 0


def test_both_sides_emit():
    """Cycles' mesh lights emit from both sides (measured in 3.4 and 4.5): an emitter facing
    up lights the floor under it as one facing down."""
    down = core.render(_floor_under([((0, 0), 0.5, 1.0, (2.0,) * 3, "down")]), SMALL)["direct"]
    up = core.render(_floor_under([((0, 0), 0.5, 1.0, (2.0,) * 3, "up")]), SMALL)["direct"]
    assert down.mean() > 0.1
    np.testing.assert_allclose(up, down, rtol=0.02)


def test_large_dim_and_small_bright_emitters_both_converge():
    """Sampled by power: a 2 m panel of radiance 1 and a 10 cm one of radiance 400 (the same
    power), each over the receiver, add up to the sum of their form factors."""
    panel = ((0.0, 0.0), 1.0, 2.0, (1.0,) * 3, "down")
    spot = ((0.0, 0.0), 0.05, 0.5, (400.0,) * 3, "down")
    r = core.render(_floor_under([panel, spot]), dict(SMALL, emitter_samples=64))
    expected = 0.8 * (1.0 * _square_form_factor(1.0, 2.0) + 400.0 * _square_form_factor(0.05, 0.5))
    got = float(r["direct"][..., 0].mean())
    print(f"two emitters: {got:.5f} expected {expected:.5f}")
    assert got == pytest.approx(expected, rel=5e-3)


def test_the_plan_leaves_out_what_cannot_matter():
    plain = core.render(cs.cornell_box("spot"), SMALL)
    assert not plain["stats"]["plan_emitters"] and "no surface emits" in plain["stats"]["emit_reason"]
    faint = _floor_under([((0, 0), 1.0, 1.0, (1e-6,) * 3, "down")])
    r = core.render(faint, SMALL)
    assert not r["stats"]["plan_emitters"] and "below" in r["stats"]["emit_reason"]
    assert not r["direct"].any()
    forced = core.render(faint, dict(SMALL, force_all=1))
    assert forced["stats"]["plan_emitters"]
    assert 0 < float(forced["direct"].max()) <= core.DEFAULT_SETTINGS["prune_radiance"]


def test_emission_shows_the_emitter_and_lights_others():
    """The camera sees the emitter in Emission (and Combined), not in Diffuse Direct; the floor
    it lights is in Diffuse Direct."""
    b = cs.SceneBuilder()
    floor = b.material((0.8,) * 3)
    lamp = b.material((0.0, 0.0, 0.0), (3.0, 2.0, 1.0))
    b.quad((-10, -10, 0), (20, 0, 0), (0, 20, 0), floor)
    b.quad((-0.2, -0.2, 1.0), (0.4, 0, 0), (0, 0.4, 0), lamp)  # faces up, toward the camera
    sc = b.scene(cs.orthographic((0, 0, 5), (0, 0, 0), 1.0, clip=(0.1, 10.0)))
    r = core.render(sc, SMALL)
    centre = r["emission"][14:18, 14:18]
    np.testing.assert_allclose(centre, np.broadcast_to((3.0, 2.0, 1.0), centre.shape), rtol=1e-6)
    assert not r["direct"][14:18, 14:18].any()
    assert r["direct"][2, 2].min() > 1e-3 and not r["emission"][2, 2].any()


def test_emitter_light_is_the_same_for_any_thread_count():
    sc = cs.cornell_box("spot", power=0.0)
    sc["mat_emission"] = np.array(sc["mat_emission"], dtype=np.float32)
    sc["mat_emission"][0] = (0.5, 0.4, 0.3)  # the white walls glow
    images = [core.render(sc, dict(SMALL, width=40, height=36, threads=t)) for t in (1, 2, 3)]
    assert images[0]["stats"]["plan_emitters"]
    for other in images[1:]:
        for plane in ("combined", "direct"):
            assert np.array_equal(images[0][plane], other[plane]), plane
