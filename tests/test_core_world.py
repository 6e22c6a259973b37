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


@pytest.mark.parametrize("with_map", [False, True])
def test_world_light_is_the_same_for_any_thread_count(with_map):
    sc = dict(cs.cornell_box("sun", ceiling=False), world=(0.3, 0.5, 0.9))
    if with_map:
        sc["world_map"] = _map(sky=1.0, ground=0.2, sun=(0.6, 0.8, 1, 200.0))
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


# ----------------------------------------------------------------------------- world maps

def _map(width=64, height=32, sky=1.0, ground=0.0, sun=None):
    """An equirectangular map (H, W, 3), row 0 at the bottom: `sky` above the horizon,
    `ground` below, and optionally a bright square `sun` = (u, v, half-size in texels, value)."""
    m = np.zeros((height, width, 3), dtype=np.float32)
    m[height // 2:] = sky
    m[:height // 2] = ground
    if sun is not None:
        u, v, r, value = sun
        x, y = int(u * width), int(v * height)
        m[y - r:y + r, x - r:x + r] = value
    return m


def _map_lookup(m, d):
    """rsm_world_map_at in numpy, for directions d (..., 3) (identity rotation)."""
    H, W = m.shape[:2]
    u = 0.5 - np.arctan2(d[..., 1], d[..., 0]) / (2 * np.pi)
    v = 0.5 + np.arcsin(np.clip(d[..., 2], -1, 1)) / np.pi
    x = u * W - 0.5
    y = np.clip(v * H - 0.5, 0, H - 1)
    x0 = np.floor(x).astype(int)
    y0 = np.floor(y).astype(int)
    fx, fy = (x - x0)[..., None], (y - y0)[..., None]
    x0 %= W
    x1 = (x0 + 1) % W
    y1 = np.minimum(y0 + 1, H - 1)
    a = m[y0, x0] * (1 - fx) + m[y0, x1] * fx
    b = m[y1, x0] * (1 - fx) + m[y1, x1] * fx
    return a * (1 - fy) + b * fy


def _irradiance_up(m, n=2000):
    """Irradiance on an upward surface under map m, by midpoint quadrature over the upper
    hemisphere in (latitude, longitude)."""
    lat = (np.arange(n) + 0.5) / n * (np.pi / 2)
    lon = (np.arange(2 * n) + 0.5) / (2 * n) * 2 * np.pi
    la, lo = np.meshgrid(lat, lon, indexing="ij")
    d = np.stack([np.cos(la) * np.cos(lo), np.cos(la) * np.sin(lo), np.sin(la)], axis=-1)
    L = _map_lookup(m, d)
    dw = np.cos(la) * (np.pi / 2 / n) * (2 * np.pi / (2 * n))
    return (L * (np.sin(la) * dw)[..., None]).sum(axis=(0, 1))


def _with_map(sc, m, rotation=None):
    sc = dict(sc, world=(1.0, 1.0, 1.0), world_map=m)
    if rotation is not None:
        sc["world_map_rotation"] = rotation
    return sc


def test_map_sky_over_an_open_floor():
    """A map bright above the horizon and black below lights an open floor with pi L_sky."""
    r = core.render(_with_map(_floor(albedo=0.5), _map(sky=2.0)), SMALL)
    assert r["stats"]["plan_world"], r["stats"]["world_reason"]
    # Half the rays follow the map: the balance heuristic's noise, unbiased on the mean.
    assert float(r["direct"].mean()) == pytest.approx(1.0, rel=2e-3)
    np.testing.assert_allclose(r["direct"], 1.0, rtol=0.02)


def test_map_sun_by_quadrature():
    """A dim sky with a small bright sun 35 degrees up: the floor's irradiance against a
    quadrature of the same map (interpolated as the core does), through the importance
    sampling of the sun."""
    m = _map(width=128, height=64, sky=0.1, ground=0.0, sun=(0.3, 0.7, 2, 400.0))
    expected = 0.8 / np.pi * _irradiance_up(m)
    r = core.render(_with_map(_floor(), m), dict(SMALL, world_samples=256))
    got = r["direct"].reshape(-1, 3).mean(axis=0)
    print(f"map sun: {got} expected {expected}")
    np.testing.assert_allclose(got, expected, rtol=0.01)


def test_map_rotation_turns_the_map():
    """A map turned 90 degrees about z by world_map_rotation lights the scene as the map with
    its columns shifted a quarter turn."""
    m = _map(width=64, height=32, sky=0.2, sun=(0.3, 0.7, 2, 300.0))
    quarter = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    sc = cs.cornell_box("sun", ceiling=False, power=0.0)
    sc["lights"] = sc["lights"][:0]
    settings = dict(SMALL, width=48, height=48)
    turned = core.render(_with_map(sc, m, quarter), settings)["direct"].astype(np.float64)
    shifted = core.render(_with_map(sc, np.roll(m, 16, axis=1)), settings)["direct"]
    unturned = core.render(_with_map(sc, m), settings)["direct"]

    def rel_rmse(a, b):
        return float(np.sqrt(np.mean((a - b) ** 2)) / np.mean(b))
    print(f"rotation: rel RMSE turned/shifted {rel_rmse(turned, shifted):.4f}, "
          f"turned/unturned {rel_rmse(turned, unturned):.4f}")
    # The two sample the map along different directions: alike up to the shadows' noise.
    assert turned.mean() == pytest.approx(shifted.mean(), rel=0.01)
    assert rel_rmse(turned, shifted) < 0.03
    assert rel_rmse(turned, unturned) > 0.2


def test_camera_sees_the_map_as_blender_maps_it():
    """Blender's equirectangular layout (measured in Cycles): looking along +x the camera sees
    the map's centre, along +y a quarter of the way in, and 45 degrees up three quarters up."""
    W, H = 64, 32
    m = np.zeros((H, W, 3), dtype=np.float32)
    m[..., 0] = ((np.arange(W) + 0.5) / W)[None, :]
    m[..., 1] = ((np.arange(H) + 0.5) / H)[:, None]
    b = cs.SceneBuilder()
    b.material((0.5, 0.5, 0.5))
    for target, uv in (((1, 0, 0), (0.5, 0.5)), ((0, 1, 0), (0.25, 0.5)), ((1, 0, 1), (0.5, 0.75))):
        sc = b.scene(cs.perspective((0, 0, 0), target, fov_deg=1.0), background=(1.0, 1.0, 1.0))
        sc["world_map"] = m
        r = core.render(sc, dict(SMALL, width=4, height=4))
        np.testing.assert_allclose(r["combined"][1:3, 1:3, :2].mean(axis=(0, 1)), uv, atol=0.01)


def test_bad_world_maps_are_refused():
    sc = _floor()
    for bad, words in (
            (dict(world_map=_map() * np.nan), "world_map"),
            (dict(world_map=-_map(sky=1.0)), "world_map"),
            (dict(world_map=_map(), world_map_rotation=np.diag([1.0, 1.0, 2.0])), "rotation"),
            (dict(world_map=np.zeros((4, 4))), "world_map")):
        with pytest.raises(ValueError, match=words):
            core.render(dict(sc, **bad), SMALL)


def test_map_sun_in_full_sight_is_noise_free():
    """A map whose only light is a small sun (split off and sampled at every pixel, per texel):
    an open floor gets the sun texels' irradiance, L x the integral of cos over each texel, at
    every pixel with little noise: what is left is the receiver's cosine across the sun's 4
    rows of texels (+-5 %), which its distribution does not hold, over 16 stratified rays."""
    W, H = 128, 64
    m = _map(width=W, height=H, sky=0.0, ground=0.0, sun=(0.3, 0.75, 2, 500.0))
    m[H // 2:] += 0.01  # a faint sky, so that the sun is a sun and not the whole map
    sun = m[..., 0] > 1.0
    lat0 = (np.arange(H) / H - 0.5) * np.pi
    lat1 = ((np.arange(H) + 1) / H - 0.5) * np.pi
    per_texel = (2 * np.pi / W) * 0.5 * (np.sin(lat1) ** 2 - np.sin(lat0) ** 2)  # cos = sin(lat)
    E_sun = float((m[..., 0] * sun * per_texel[:, None]).sum())
    E_sky = np.pi * 0.01
    r = core.render(_with_map(_floor(albedo=0.5), m), SMALL)
    d = r["direct"][..., 0]
    print(f"sun in sight: mean {d.mean():.5f} expected {0.5 / np.pi * (E_sun + E_sky):.5f}, "
          f"std {d.std() / d.mean():.2e}")
    assert float(d.mean()) == pytest.approx(0.5 / np.pi * (E_sun + E_sky), rel=2e-3)
    assert d.std() / d.mean() < 0.01
