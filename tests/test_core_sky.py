"""The Nishita and Preetham skies' maps (csrc/rsm_sky.c through core.sky_map and
core.sky_preetham_map), without Blender: the Nishita sun's power kept whatever the map's size,
its disc darker at its limb, the parameters each moving the sky the way the model says, an
elevation past the pole wrapped as Cycles wraps it, the Preetham sky's symmetry and sun, the
same texels for any thread count, and every refused input named. (The maps' agreement with
Cycles' own skies, direction by direction, is tests/test_sky_model.py's, and with Cycles'
renders under them tests/test_cycles_sky.py's; see the README's figures.)"""

import math

import numpy as np
import pytest

from rsm_render import core

DEFAULT = dict(sun_elevation=math.radians(30.0), sun_rotation=math.radians(120.0),
               sun_size=math.radians(0.545), sun_intensity=1.0, altitude=0.0, air_density=1.0,
               dust_density=1.0, ozone_density=1.0, sun_disc=True)


def _directions(width, height):
    u = (np.arange(width) + 0.5) / width
    v = (np.arange(height) + 0.5) / height
    phi = (0.5 - u)[None, :] * 2.0 * math.pi
    lat = (v - 0.5)[:, None] * math.pi
    d = np.stack(np.broadcast_arrays(np.cos(lat) * np.cos(phi), np.cos(lat) * np.sin(phi),
                                     np.sin(lat)), axis=-1)
    solid = np.broadcast_to(np.cos(lat) * (2 * math.pi / width) * (math.pi / height),
                            (height, width))
    return d, solid


def _sun_power(pixels, params, near_deg=2.0):
    """The map's sun: its texels' radiance over the sky's, integrated over their solid angle."""
    h, w, _ = pixels.shape
    d, solid = _directions(w, h)
    no_sun, _ = core.sky_map(dict(params, sun_disc=False), w, h)
    sun = np.array(core.sky_map(params, 2, 1)[1]["sun_direction"])
    near = d @ sun > math.cos(math.radians(near_deg))
    return ((pixels - no_sun) * solid[..., None])[near].sum(axis=0)


def test_sun_direction_and_power_at_any_size():
    e, r = DEFAULT["sun_elevation"], DEFAULT["sun_rotation"]
    powers = []
    for width in (256, 1024, 2048):
        pixels, info = core.sky_map(DEFAULT, width, width // 2)
        np.testing.assert_allclose(info["sun_direction"],
                                   [math.cos(e) * math.sin(r), math.cos(e) * math.cos(r),
                                    math.sin(e)], atol=1e-6)
        powers.append(_sun_power(pixels, DEFAULT))
        # The disc's irradiance the core reports is what its texels hold, to the sampling of
        # the disc over the texels (16 x 16 points each).
        np.testing.assert_allclose(powers[-1], info["sun_irradiance"], rtol=0.01)
    np.testing.assert_allclose(powers, [powers[-1]] * 3, rtol=0.01)
    # The brightest texel is the sun's.
    pixels, _ = core.sky_map(DEFAULT, 1024, 512)
    d, _ = _directions(1024, 512)
    brightest = d.reshape(-1, 3)[np.argmax(pixels.sum(-1))]
    assert brightest @ np.array(info["sun_direction"]) > math.cos(math.radians(0.5))


def test_disc_limb_darkening_and_intensity():
    """A wide disc (10 degrees) high in the sky: its centre brighter than its edge by the
    limb darkening's 1 / 0.4 at most, and its power linear in the sun's intensity."""
    wide = dict(DEFAULT, sun_size=math.radians(10.0), sun_elevation=math.radians(60.0))
    pixels, info = core.sky_map(wide, 1024, 512)
    d, _ = _directions(1024, 512)
    sun = np.array(info["sun_direction"])
    angle = np.degrees(np.arccos(np.clip(d @ sun, -1, 1)))
    centre = pixels[angle < 0.5].mean(axis=0)
    edge = pixels[(angle > 4.6) & (angle < 4.8)].mean(axis=0)
    ratio = edge / centre
    assert np.all(ratio > 0.4) and np.all(ratio < 0.75), ratio
    _, half = core.sky_map(dict(wide, sun_intensity=0.5), 8, 4)
    np.testing.assert_allclose(half["sun_irradiance"], 0.5 * np.array(info["sun_irradiance"]),
                               rtol=1e-5)
    _, none = core.sky_map(dict(wide, sun_disc=False), 8, 4)
    assert none["sun_irradiance"] == (0.0, 0.0, 0.0)


def test_parameters_move_the_sky():
    """Each parameter as the model has it: a lower sun reddens its light, more air dims the
    sun, brightens the sky overhead and reddens the horizon, no air and no dust leave a black
    sky and the sun's full light, the sky is black far below the horizon and mirror-symmetric
    about the sun's azimuth."""
    base, info = core.sky_map(DEFAULT, 256, 128)
    low = core.sky_map(dict(DEFAULT, sun_elevation=math.radians(3.0)), 8, 4)[1]
    s, lo = np.array(info["sun_irradiance"]), np.array(low["sun_irradiance"])
    assert lo[2] / lo[0] < 0.7 * s[2] / s[0] and lo.sum() < s.sum()
    thick_info = core.sky_map(dict(DEFAULT, air_density=3.0), 8, 4)[1]
    assert thick_info["sun_irradiance"][2] < info["sun_irradiance"][2]
    clear, _ = core.sky_map(dict(DEFAULT, sun_disc=False), 256, 128)
    thick, _ = core.sky_map(dict(DEFAULT, air_density=3.0, sun_disc=False), 256, 128)
    # Three times the air: the sky overhead (50 degrees up and higher) brighter, the horizon
    # (its first 3 degrees) redder, its blue scattered away on the long way through the air.
    up, horizon = slice(100, 128), slice(64, 66)
    assert np.all(thick[up].mean(axis=(0, 1)) > 1.3 * clear[up].mean(axis=(0, 1)))
    blue_over_red = [m[horizon, :, 2].mean() / m[horizon, :, 0].mean() for m in (clear, thick)]
    assert blue_over_red[1] < 0.5 * blue_over_red[0], blue_over_red
    empty, empty_info = core.sky_map(dict(DEFAULT, air_density=0.0, dust_density=0.0,
                                          sun_disc=False), 64, 32)
    assert float(empty.max()) == 0.0
    assert np.all(np.isfinite(base)) and float(base.min()) >= 0.0
    assert float(base[:int(128 * (0.5 - math.asin(0.4) / math.pi)) - 1].max()) == 0.0
    # Mirror symmetry about the sun's azimuth (rotation 0: the sun toward +y, u = 0.25, between
    # texels 63 and 64 of 256).
    sym, _ = core.sky_map(dict(DEFAULT, sun_rotation=0.0, sun_disc=False), 256, 128)
    np.testing.assert_allclose(sym, sym[:, (127 - np.arange(256)) % 256], rtol=1e-4, atol=1e-6)


def test_elevation_wraps_over_the_pole():
    """An elevation past 90 degrees is the sun on the other side (Cycles wraps it so that an
    animated sun can go round): elevation 180 - e at rotation r + 180 is elevation e at r."""
    over = dict(DEFAULT, sun_elevation=math.pi - DEFAULT["sun_elevation"],
                sun_rotation=DEFAULT["sun_rotation"] + math.pi)
    a, info_a = core.sky_map(DEFAULT, 256, 128)
    b, info_b = core.sky_map(over, 256, 128)
    np.testing.assert_allclose(info_b["sun_direction"], info_a["sun_direction"], atol=1e-5)
    np.testing.assert_allclose(b, a, rtol=2e-3, atol=1e-4)
    c, _ = core.sky_map(dict(DEFAULT, sun_elevation=DEFAULT["sun_elevation"] + 4 * math.pi),
                        256, 128)
    np.testing.assert_allclose(c, a, rtol=2e-3, atol=1e-4)


def test_preetham_sky():
    """The Preetham sky: brightest toward its sun, mirror-symmetric about the sun's azimuth,
    the ground lit, the direction's length not mattering; refused values named."""
    sun = (0.0, 0.8, 0.6)  # toward +y: u = 0.25
    m = core.sky_preetham_map(sun, 3.0, 256, 128)
    assert np.all(np.isfinite(m)) and float(m.min()) >= 0.0
    d, _ = _directions(256, 128)
    assert d.reshape(-1, 3)[np.argmax(m[..., 1])] @ np.array(sun) > 0.97
    np.testing.assert_allclose(m, m[:, (127 - np.arange(256)) % 256], rtol=1e-4, atol=1e-6)
    # Below the horizon the zenith angle is held at the horizon's (the angle to the sun is not):
    # no fade to black there, unlike Nishita's.
    assert m[10].mean() > 0.5 * m[63].mean()
    np.testing.assert_array_equal(core.sky_preetham_map((0.0, 4.0, 3.0), 3.0, 256, 128), m)
    for direction, turbidity, name in (((0.0, 0.0, 0.0), 3.0, "no length"),
                                       ((0.0, float("nan"), 1.0), 3.0, "sun_direction"),
                                       ((0.0, 0.0, 1.0), float("inf"), "turbidity"),
                                       ((0.0, 0.0, 1.0), -1.0, "turbidity")):
        with pytest.raises(ValueError, match=name):
            core.sky_preetham_map(direction, turbidity, 16, 8)


def test_thread_count_does_not_change_the_texels():
    a, _ = core.sky_map(DEFAULT, 512, 256, threads=1)
    b, _ = core.sky_map(DEFAULT, 512, 256, threads=3)
    assert np.array_equal(a, b)
    p = core.sky_preetham_map((0.3, -0.6, 0.5), 3.0, 512, 256, threads=1)
    assert np.array_equal(p, core.sky_preetham_map((0.3, -0.6, 0.5), 3.0, 512, 256, threads=3))


@pytest.mark.parametrize("name,value", [
    ("sun_elevation", float("nan")), ("sun_elevation", 1e7), ("sun_size", -0.1),
    ("sun_size", 2.0), ("sun_intensity", float("inf")), ("sun_intensity", -1.0),
    ("altitude", float("nan")), ("air_density", -1.0), ("dust_density", 1e4),
    ("ozone_density", float("-inf")), ("sun_rotation", float("nan")),
])
def test_refused_parameters_are_named(name, value):
    with pytest.raises(ValueError, match=name):
        core.sky_map(dict(DEFAULT, **{name: value}), 16, 8)


def test_refused_sizes_and_arrays():
    with pytest.raises(ValueError, match="size"):
        core.sky_map(DEFAULT, 1, 1)
    with pytest.raises(ValueError, match="size"):
        core.sky_map(DEFAULT, 40000, 8)
    from rsm_render import _core
    with pytest.raises(ValueError, match="texels"):
        _core.sky_map(DEFAULT, np.zeros((4, 4, 3), np.float32), 8, 4, 0)
    with pytest.raises(ValueError, match="float32"):
        _core.sky_map(DEFAULT, np.zeros((4, 8, 3), np.float64), 8, 4, 0)
    with pytest.raises(ValueError, match="exactly"):
        _core.sky_map(dict(DEFAULT, extra=1.0), np.zeros((4, 8, 3), np.float32), 8, 4, 0)
    with pytest.raises(ValueError, match="sun_size"):
        _core.sky_map(dict(DEFAULT, sun_size="wide"), np.zeros((4, 8, 3), np.float32), 8, 4, 0)
    with pytest.raises(ValueError, match="altitude"):  # beyond a float: not converted
        _core.sky_map(dict(DEFAULT, altitude=1e39), np.zeros((4, 8, 3), np.float32), 8, 4, 0)
    with pytest.raises(TypeError):
        _core.sky_preetham_map((0.0, 1.0), 3.0, np.zeros((4, 8, 3), np.float32), 8, 4, 0)
    read_only = np.zeros((4, 8, 3), np.float32)
    read_only.flags.writeable = False
    with pytest.raises(ValueError, match="writable"):
        _core.sky_map(DEFAULT, read_only, 8, 4, 0)
