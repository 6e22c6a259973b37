"""The world's guide (csrc/rsm_world.h): where the camera's surfaces see little of the world,
half its rays aim at where a pilot saw the world's light leave the scene's box. Checked on a
closed room with a skylight, whose floor's irradiance under a constant world is the
skylight's form factor, and under a map a quadrature over the skylight: the mean is the
unguided one (no bias), the noise far less, any thread count gives the same pixels, and an
open scene is not guided at all."""

import math

import numpy as np
import pytest

from rsm_render import core
import core_scenes as cs
from test_core_world import WHITE_SKY, _map, _map_lookup, _square_form_factor

SMALL = {"width": 32, "height": 32, "aa_samples": 4}
ROOM, HEIGHT, ALBEDO = 2.0, 2.0, 0.8   # the room's half-width and height (m), the floor's albedo


def _skylight_room(hole):
    """A closed 4 x 4 x 2 m room with a square hole of half-side `hole` in the middle of its
    ceiling; an orthographic camera inside looks straight down at a 10 cm patch of the floor
    under the hole's centre."""
    b = cs.SceneBuilder()
    floor, wall = b.material((ALBEDO,) * 3), b.material((0.5, 0.5, 0.5))
    r, h = ROOM, HEIGHT
    b.quad((-r, -r, 0), (2 * r, 0, 0), (0, 2 * r, 0), floor)
    for corner, u in (((-r, -r, 0), (2 * r, 0, 0)), ((r, -r, 0), (0, 2 * r, 0)),
                      ((r, r, 0), (-2 * r, 0, 0)), ((-r, r, 0), (0, -2 * r, 0))):
        b.quad(corner, (0, 0, h), u, wall)  # facing in
    # The ceiling around the hole, facing down: four strips.
    for corner, u, v in (((-r, -r, h), (0, 2 * r, 0), (r - hole, 0, 0)),
                         ((hole, -r, h), (0, 2 * r, 0), (r - hole, 0, 0)),
                         ((-hole, -r, h), (0, r - hole, 0), (2 * hole, 0, 0)),
                         ((-hole, hole, h), (0, r - hole, 0), (2 * hole, 0, 0))):
        b.quad(corner, u, v, wall)
    return b.scene(cs.orthographic((0, 0, 1.0), (0, 0, 0), 0.05, clip=(0.1, 10.0)))


def test_skylight_is_guided_and_unbiased():
    """Under a white world the floor below a 1 m skylight 2 m up gets rho L F (F = 0.0735):
    the pilot sees the world through a few per cent of its rays, so the world is guided, and
    the default 128 rays give the form factor at every pixel."""
    expected = ALBEDO * _square_form_factor(0.5, HEIGHT)
    r = core.render(dict(_skylight_room(0.5), world=WHITE_SKY), SMALL)
    st = r["stats"]
    print(f"skylight: free share {st['world_free_share']:.4f}, mean {r['direct'].mean():.5f}, "
          f"expected {expected:.5f}, pixel spread {r['direct'][..., 0].std() / expected:.4f}")
    assert st["plan_world"] and st["world_guided"]
    assert 0.0 < st["world_free_share"] < 0.25
    direct = r["direct"][..., 0]
    assert np.isfinite(r["combined"]).all()
    assert float(direct.mean()) == pytest.approx(expected, rel=0.01)
    # The pixels' spread: measured 1.5 % (at most 5.3 % off); unguided, 7.2 % (26 % off), which
    # the guide's 128 rays beat 1024 unguided ones (1.5 %).
    assert float(direct.std()) / expected < 0.03
    np.testing.assert_allclose(direct, expected, rtol=0.10)


def test_skylight_converges_with_more_rays():
    """Traced at every pixel (no grid), the guided estimate converges to the form factor: the
    mean within 2 % at 16 rays (measured 0.9 %), 1 % at 128 and 0.5 % at 1024 (0.1 % each), the
    pixels' spread falling with the rays (measured 25 %, 2.4 % and 0.47 %), every value finite
    and none over the whole sky's rho L."""
    expected = ALBEDO * _square_form_factor(0.5, HEIGHT)
    spread = {}
    for rays, tol in ((16, 0.02), (128, 0.01), (1024, 0.005)):
        r = core.render(dict(_skylight_room(0.5), world=WHITE_SKY),
                        dict(SMALL, world_samples=rays, interpolation=0))
        direct = r["direct"][..., 0]
        assert np.isfinite(direct).all() and (direct >= 0).all() and (direct <= ALBEDO).all()
        assert float(direct.mean()) == pytest.approx(expected, rel=tol), rays
        spread[rays] = float(direct.std()) / expected
    print(f"skylight spread by rays: {spread}")
    assert spread[1024] < spread[128] / 2 < spread[16] / 4


def test_small_skylight_stays_finite():
    """A 10 cm skylight 2 m up (a share of 0.07 % of the sky): a few dozen of the pilot's rays
    find it, enough to guide; the floor's light is finite, bounded by the whole sky's, and on
    the mean within 5 % of the form factor (measured 2 %)."""
    expected = ALBEDO * _square_form_factor(0.05, HEIGHT)
    r = core.render(dict(_skylight_room(0.05), world=WHITE_SKY), SMALL)
    direct = r["direct"][..., 0]
    print(f"small skylight: free share {r['stats']['world_free_share']:.2g}, "
          f"mean {direct.mean():.3g}, expected {expected:.3g}")
    assert r["stats"]["world_guided"]
    assert np.isfinite(r["combined"]).all() and (direct >= 0).all() and (direct <= ALBEDO).all()
    assert float(direct.mean()) == pytest.approx(expected, rel=0.05)


def _skylight_quadrature(m, hole, n=400):
    """Irradiance at the floor's centre from map m through the skylight: midpoint quadrature
    over the hole's area, L(d) cos_floor cos_hole / r^2 dA."""
    s = (np.arange(n) + 0.5) / n * 2 * hole - hole
    x, y = np.meshgrid(s, s, indexing="ij")
    v = np.stack([x, y, np.full_like(x, HEIGHT)], axis=-1)
    r2 = (v ** 2).sum(axis=-1)
    d = v / np.sqrt(r2)[..., None]
    cos2 = (HEIGHT / np.sqrt(r2)) ** 2
    dA = (2 * hole / n) ** 2
    return (_map_lookup(m, d) * (cos2 / r2 * dA)[..., None]).sum(axis=(0, 1))


def test_skylight_under_a_map():
    """A map with a sky brightening toward the zenith and a dim ground, through the skylight:
    the guide, the map's distribution and the cosine's rays together (balance heuristic) give
    the quadrature's irradiance on the mean, in colour."""
    m = _map(width=128, height=64, sky=0.0)
    lat = ((np.arange(64) + 0.5) / 64 - 0.5) * np.pi
    m[:, :, 0] = np.where(lat > 0, 0.5 + np.sin(lat), 0.1)[:, None]
    m[:, :, 1] = np.where(lat > 0, 1.0, 0.1)[:, None]
    m[:, :, 2] = np.where(lat > 0, 2.0 - np.sin(lat), 0.1)[:, None]
    expected = ALBEDO / math.pi * _skylight_quadrature(m, 0.5)
    sc = dict(_skylight_room(0.5), world=(1.0, 1.0, 1.0), world_map=m)
    r = core.render(sc, SMALL)
    got = r["direct"].reshape(-1, 3).mean(axis=0)
    print(f"skylight under a map: {got} expected {expected}")
    assert r["stats"]["world_guided"]
    np.testing.assert_allclose(got, expected, rtol=0.01)


def test_open_floor_is_not_guided():
    """A floor under the open sky: the cosine's rays all get through; no guide."""
    from test_core_world import _floor
    r = core.render(_floor(), SMALL)
    assert not r["stats"]["world_guided"]
    assert r["stats"]["world_free_share"] == pytest.approx(1.0)


def test_guided_world_is_the_same_for_any_thread_count():
    sc = dict(_skylight_room(0.5), world=(0.3, 0.5, 0.9))
    images = [core.render(sc, dict(SMALL, width=40, height=36, threads=t)) for t in (1, 2, 3)]
    assert images[0]["stats"]["world_guided"]
    for other in images[1:]:
        for plane in ("combined", "direct", "indirect"):
            assert np.array_equal(images[0][plane], other[plane]), plane
