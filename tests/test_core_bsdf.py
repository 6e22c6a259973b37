"""The diffuse lobes of mat_bsdf from the C core alone (no Blender): Burley's (Blender 3.x's
Principled diffuse) against its formula where the answer is exact, its response to a uniform
sky against a numerical integral of the formula, Lambert rows changing nothing, and bad rows
refused by name."""

import numpy as np
import pytest

from rsm_render import core
import core_scenes as cs

ALBEDO = 0.8
SMALL = {"width": 16, "height": 16, "aa_samples": 1, "indirect": 0}


def burley(roughness, cos_l, cos_v, cos_lv):
    """g(L, V): Cycles' Principled diffuse of Blender 3.x over Lambert's (rsm_bsdf.h)."""
    fl, fv = (1.0 - cos_l) ** 5, (1.0 - cos_v) ** 5
    rr = roughness * (1.0 + cos_lv)
    return (1.0 - 0.5 * fv) * (1.0 - 0.5 * fl) + rr * (fl + fv + fl * fv * (rr - 1.0))


def direction(theta_deg, phi_deg=0.0):
    t, p = np.radians(theta_deg), np.radians(phi_deg)
    return np.array([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)])


def plane(model, roughness, view_deg):
    """A 100 m plane at z = 0 of one material, an orthographic camera 20 m away at view_deg
    off its normal (in the xz plane), 0.4 m wide: at 88 degrees it sees 11.5 m of the plane."""
    b = cs.SceneBuilder()
    m = b.material((ALBEDO,) * 3)
    b.quad((-50, -50, 0), (100, 0, 0), (0, 100, 0), m)
    sc = b.scene(cs.orthographic(20.0 * direction(view_deg), (0, 0, 0), 0.2, clip=(0.1, 40.0)))
    sc["mat_bsdf"] = np.array([[model, roughness]], dtype=np.float32)
    return sc, b


@pytest.mark.parametrize("roughness", [0.0, 0.5, 1.0])
@pytest.mark.parametrize("light_deg,light_phi,view_deg", [
    (0.0, 0.0, 60.0),     # light along the normal, seen at a slant
    (70.0, 0.0, 70.0),    # light behind the camera: the retro-reflection
    (50.0, 180.0, 30.0),  # light on the other side
    (80.0, 90.0, 0.0),    # grazing light, seen along the normal
])
def test_burley_under_a_sun_is_its_formula(roughness, light_deg, light_phi, view_deg):
    """Under a sun of irradiance E facing it, the plane's radiance is rho / pi x E cos(L) x
    g(L, V) at every pixel (the sun's light and the view are the same over the plane)."""
    E = 3.0
    sc, b = plane(core.DIFFUSE_BURLEY, roughness, view_deg)
    L, V = direction(light_deg, light_phi), direction(view_deg)
    b.light(core.LIGHT_SUN, (E,) * 3, matrix=cs.look_at(L, (0, 0, 0)))
    sc["lights"] = np.array(b.lights, dtype=np.float32)
    r = core.render(sc, SMALL)
    expect = ALBEDO / np.pi * E * L[2] * burley(roughness, L[2], V[2], float(L @ V))
    np.testing.assert_allclose(r["combined"][..., :3], expect, rtol=2e-5)
    np.testing.assert_allclose(r["direct"], expect, rtol=2e-5)
    # The albedo pass is the colour, as Cycles' Diffuse Color (the lobe is in the light).
    np.testing.assert_allclose(r["albedo"], ALBEDO, rtol=1e-6)


def sky_response(roughness, cos_v, n=600):
    """a(V) = 1/pi x the integral of g(L, V) cos(L) over the hemisphere of L, by the midpoint
    rule on (cos L, azimuth): independent of the core's closed form."""
    mu = (np.arange(n) + 0.5) / n
    phi = (np.arange(2 * n) + 0.5) / (2 * n) * 2 * np.pi
    mu_l, ph = np.meshgrid(mu, phi, indexing="ij")
    s_l, s_v = np.sqrt(1 - mu_l ** 2), np.sqrt(1 - cos_v ** 2)
    cos_lv = mu_l * cos_v + s_l * s_v * np.cos(ph)
    g = burley(roughness, mu_l, cos_v, cos_lv)
    # d omega = d mu d phi: (1/pi) sum g mu dmu dphi
    return float((g * mu_l).sum() * (1.0 / n) * (np.pi / n) / np.pi)


@pytest.mark.parametrize("roughness", [0.0, 0.5, 1.0])
@pytest.mark.parametrize("view_deg", [0.0, 45.0, 75.0, 88.0])
def test_burley_under_an_open_sky_is_its_hemispherical_response(roughness, view_deg):
    """A plane that sees the whole of a constant sky of radiance W: rho a(V) W, a(V) the
    lobe's cosine-weighted mean over the sky (what the bounce and the world's light use)."""
    W = 1.0
    sc, _ = plane(core.DIFFUSE_BURLEY, roughness, view_deg)
    sc["world"] = (W, W, W)
    r = core.render(sc, SMALL)
    expect = ALBEDO * W * sky_response(roughness, np.cos(np.radians(view_deg)))
    np.testing.assert_allclose(r["direct"], expect, rtol=1e-4)


def test_response_bounds():
    """The sky response at every roughness (its clamps 0 and 1 included) and every view down
    to grazing: finite, positive, below Burley's largest (1.56, at roughness 1 and grazing),
    and Lambert's 1 - 1/42 facing the light at roughness 0."""
    for roughness in (0.0, 0.25, 0.5, 0.75, 1.0):
        for cos_v in (1e-4, 0.01, 0.1, 0.5, 1.0):
            a = sky_response(roughness, cos_v, n=200)
            assert np.isfinite(a) and 0.45 < a < 1.56
    assert sky_response(0.0, 1.0) == pytest.approx(1.0 - 1.0 / 42.0, rel=1e-4)


def test_lambert_rows_change_nothing():
    """mat_bsdf rows of Lambert's lobe (whatever their roughness) render the same pixels as
    no mat_bsdf: the lobe's work is skipped, not multiplied by one."""
    sc = cs.cornell_box("spot")
    settings = {"width": 48, "height": 48, "indirect": 1, "samples": 64, "bounces": 2}
    plain = core.render(sc, settings)
    rows = np.array([[core.DIFFUSE_LAMBERT, r] for r in (0.0, 0.5, 1.0)], dtype=np.float32)
    lambert = core.render(dict(sc, mat_bsdf=rows), settings)
    for name in ("combined", "direct", "indirect"):
        assert np.array_equal(plain[name], lambert[name]), name


def test_burley_bounce_is_bounded_and_brighter():
    """The Cornell box of Burley's lobe at roughness 1: finite, and its bounce brighter than
    Lambert's by less than the lobe's largest response (1.56)."""
    sc = cs.cornell_box("spot")
    settings = {"width": 48, "height": 48, "indirect": 1, "samples": 64}
    lambert = core.render(sc, dict(settings))
    rows = np.array([[core.DIFFUSE_BURLEY, 1.0]] * 3, dtype=np.float32)
    r = core.render(dict(sc, mat_bsdf=rows), settings)
    assert np.isfinite(r["combined"]).all()
    ratio = r["indirect"].mean() / lambert["indirect"].mean()
    assert 1.0 < ratio < 1.56


@pytest.mark.parametrize("rows,pattern", [
    ([[2, 0.5]] * 3, r"mat_bsdf\[0\]\.model = 2"),
    ([[0, 0.5], [np.nan, 0.5], [0, 0.5]], r"mat_bsdf\[1\]\.model = nan"),
    ([[1, 0.5], [1, 0.5], [1, np.nan]], r"mat_bsdf\[2\]\.roughness = nan"),
    ([[1, -0.1]] * 3, r"mat_bsdf\[0\]\.roughness = -0\.1"),
    ([[1, 1.5]] * 3, r"mat_bsdf\[0\]\.roughness = 1\.5"),
    ([[1, np.inf]] * 3, r"mat_bsdf\[0\]\.roughness = inf"),
    ([[1, 0.5]] * 2, r"mat_bsdf"),        # a row short of the materials
    ([[1, 0.5, 0.0]] * 3, r"mat_bsdf"),   # a column too many
])
def test_bad_rows_are_refused_by_name(rows, pattern):
    sc = dict(cs.cornell_box("spot"), mat_bsdf=np.array(rows, dtype=np.float32))
    with pytest.raises(ValueError, match=pattern):
        core.render(sc, SMALL)
