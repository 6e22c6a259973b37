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
    sc["mat_bsdf"] = core.bsdf_row(model, roughness)[None]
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
    rows = np.stack([core.bsdf_row(core.DIFFUSE_LAMBERT, r) for r in (0.0, 0.5, 1.0)])
    lambert = core.render(dict(sc, mat_bsdf=rows), settings)
    for name in ("combined", "direct", "indirect"):
        assert np.array_equal(plain[name], lambert[name]), name


def test_burley_bounce_is_bounded_and_brighter():
    """The Cornell box of Burley's lobe at roughness 1: finite, and its bounce brighter than
    Lambert's by less than the lobe's largest response (1.56)."""
    sc = cs.cornell_box("spot")
    settings = {"width": 48, "height": 48, "indirect": 1, "samples": 64}
    lambert = core.render(sc, dict(settings))
    rows = np.stack([core.bsdf_row(core.DIFFUSE_BURLEY, 1.0)] * 3)
    r = core.render(dict(sc, mat_bsdf=rows), settings)
    assert np.isfinite(r["combined"]).all()
    ratio = r["indirect"].mean() / lambert["indirect"].mean()
    assert 1.0 < ratio < 1.56


def _rows(**changes):
    """Three rows (the Cornell box's materials) of Burley's lobe with one column changed."""
    row = core.bsdf_row(core.DIFFUSE_BURLEY, 0.5)
    rows = np.stack([row] * 3)
    for name, (index, value) in changes.items():
        rows[index, core.BSDF_COLUMNS.index(name)] = value
    return rows


@pytest.mark.parametrize("rows,pattern", [
    (_rows(model=(0, 2)), r"mat_bsdf\[0\]\.model = 2 must be a whole number in \[0, 1\]"),
    (_rows(model=(1, np.nan)), r"mat_bsdf\[1\]\.model = nan"),
    (_rows(model=(0, 0.5)), r"mat_bsdf\[0\]\.model = 0\.5 must be a whole number"),
    (_rows(roughness=(2, np.nan)), r"mat_bsdf\[2\]\.roughness = nan"),
    (_rows(roughness=(0, -0.1)), r"mat_bsdf\[0\]\.roughness = -0\.1"),
    (_rows(roughness=(0, 1.5)), r"mat_bsdf\[0\]\.roughness = 1\.5"),
    (_rows(roughness=(0, np.inf)), r"mat_bsdf\[0\]\.roughness = inf"),
    (_rows(spec_model=(0, 5)), r"mat_bsdf\[0\]\.spec_model = 5"),
    (_rows(spec_weight=(0, -1)), r"mat_bsdf\[0\]\.spec_weight = -1"),
    (_rows(metallic=(1, np.nan)), r"mat_bsdf\[1\]\.metallic = nan"),
    (_rows(specular=(0, 1.01)), r"mat_bsdf\[0\]\.specular = 1\.01"),
    (_rows(ior=(0, 0.9)), r"mat_bsdf\[0\]\.ior = 0\.9 must be a number in \[1, 100\]"),
    (_rows(tint_g=(0, -np.inf)), r"mat_bsdf\[0\]\.tint_g = -inf"),
    (_rows(multiscatter=(2, 0.5)), r"mat_bsdf\[2\]\.multiscatter = 0\.5"),
    (_rows()[:2], r"mat_bsdf"),                        # a row short of the materials
    (np.zeros((3, len(core.BSDF_COLUMNS) + 1)), r"mat_bsdf"),  # a column too many
])
def test_bad_rows_are_refused_by_name(rows, pattern):
    sc = dict(cs.cornell_box("spot"), mat_bsdf=np.asarray(rows, dtype=np.float32))
    with pytest.raises(ValueError, match=pattern):
        core.render(sc, SMALL)


# ---- specular lobes --------------------------------------------------------------------------

def point_plane(row, albedo=ALBEDO, power=1000.0, height=2.0):
    """A plane under a point light `height` above, seen straight down at the light's foot by an
    orthographic camera 2 cm wide: L = V = N there (to within 0.3 degrees)."""
    sc = cs.plane_under_point(power, height, albedo=albedo)
    sc["camera"] = cs.orthographic((0, 0, 5), (0, 0, 0), 0.01, clip=(0.1, 10.0))
    sc["mat_bsdf"] = np.asarray(row, dtype=np.float32)[None]
    return sc, power / (4 * np.pi * height ** 2)


def ggx_peak(roughness):
    """D G / (4 cos L cos V) at L = V = N: 1 / (4 pi alpha^2), alpha = roughness^2."""
    return 1.0 / (4 * np.pi * roughness ** 4)


def ggx_albedo_normal(roughness, n=2000):
    """The GGX lobe's albedo with F = 1 toward the normal (height-correlated G), by the
    midpoint rule over the light's polar angle (azimuth-free at normal view)."""
    a2 = roughness ** 4
    theta = (np.arange(n) + 0.5) / n * (np.pi / 2)
    mu = np.cos(theta)
    # L at theta from N, V = N: H at theta / 2.
    ch = np.cos(theta / 2)
    D = a2 / (np.pi * (1 + (a2 - 1) * ch ** 2) ** 2)
    lam = 0.5 * (np.sqrt(1 + a2 * (1 / mu ** 2 - 1)) - 1)
    G = 1 / (1 + lam)
    f = D * G / (4 * mu)
    return float((f * mu * np.sin(theta)).sum() * (np.pi / 2 / n) * 2 * np.pi)


@pytest.mark.parametrize("roughness", [0.3, 0.5, 0.8])
def test_glossy_peak_under_a_point_light_is_the_closed_form(roughness):
    """The Glossy BSDF (4.x, single-scatter GGX) of colour c at the foot of a point light:
    c E / (4 pi alpha^2), nothing else; with Multiscatter GGX, that over E(N) (Cycles'
    compensation with F = 1 is 1 / E), E(N) integrated here."""
    c = (0.9, 0.6, 0.3)
    sc, E = point_plane(core.bsdf_row(spec_model=core.SPEC_GLOSSY_4, roughness=roughness,
                                      tint=c), albedo=0.0)
    r = core.render(sc, SMALL)
    expect = np.array(c) * E * ggx_peak(roughness)
    np.testing.assert_allclose(r["combined"][..., :3].mean(axis=(0, 1)), expect, rtol=2e-3)
    np.testing.assert_allclose(r["glossy_direct"].mean(axis=(0, 1)), expect, rtol=2e-3)
    np.testing.assert_allclose(r["glossy_color"].mean(axis=(0, 1)), c, rtol=1e-5)
    # White, so that F_ss = 1 and the compensation is 1 / E.
    sc["mat_bsdf"] = core.bsdf_row(spec_model=core.SPEC_GLOSSY_4, roughness=roughness,
                                   multiscatter=True)[None]
    r = core.render(sc, SMALL)
    np.testing.assert_allclose(r["combined"][..., :3].mean(axis=(0, 1)),
                               E * ggx_peak(roughness) / ggx_albedo_normal(roughness), rtol=2e-3)


def test_principled_peaks_under_a_point_light():
    """At L = V = N: 4.x's metal (tint white) reflects F82(1) = its base colour, no diffuse;
    3.x's dielectric of Specular Tint 0 reflects c0 = 0.08 Specular over Burley's diffuse
    (g = 1 there); at Specular Tint 1, c0 takes the base colour's hue (its colour over
    0.3 r + 0.6 g + 0.1 b)."""
    base, roughness = (0.8, 0.4, 0.2), 0.5
    sc, E = point_plane(core.bsdf_row(roughness=roughness, spec_model=core.SPEC_PRINCIPLED_4,
                                      metallic=1.0), albedo=1.0)
    sc["mat_albedo"] = np.array([base], dtype=np.float32)
    r = core.render(sc, SMALL)
    np.testing.assert_allclose(r["combined"][..., :3].mean(axis=(0, 1)),
                               np.array(base) * E * ggx_peak(roughness), rtol=2e-3)
    assert r["direct"].max() == 0.0 and r["albedo"].max() == 0.0
    hue = np.array(base) / (0.3 * base[0] + 0.6 * base[1] + 0.1 * base[2])
    for tint, c0 in ((0.0, 0.04), (1.0, 0.04 * hue)):
        sc["mat_bsdf"] = core.bsdf_row(core.DIFFUSE_BURLEY, roughness, core.SPEC_PRINCIPLED_3,
                                       specular=0.5, tint=(tint,) * 3)[None]
        r = core.render(sc, SMALL)
        np.testing.assert_allclose(r["combined"][..., :3].mean(axis=(0, 1)),
                                   np.array(base) * E / np.pi + c0 * E * ggx_peak(roughness),
                                   rtol=2e-3)
        np.testing.assert_allclose(r["direct"].mean(axis=(0, 1)), np.array(base) * E / np.pi,
                                   rtol=1e-4)


def furnace(row, view_deg, n_mu=32, n_phi=64, base=(1.0, 1.0, 1.0)):
    """What a plane reflects toward V of light from every direction of its hemisphere alike:
    n_mu x n_phi suns on the midpoint rule in (cos L, azimuth), each of irradiance its solid
    angle's share, unshadowed: the pixel is the directional albedo, diffuse and specular."""
    sc, b = plane(core.DIFFUSE_LAMBERT, 0.5, view_deg)
    sc["mat_albedo"] = np.array([base], dtype=np.float32)
    sc["mat_bsdf"] = np.asarray(row, dtype=np.float32)[None]
    d = (1.0 / n_mu) * (2 * np.pi / n_phi)
    for i in range(n_mu):
        mu = (i + 0.5) / n_mu
        for j in range(n_phi):
            L = direction(np.degrees(np.arccos(mu)), (j + 0.5) * 360.0 / n_phi)
            b.light(core.LIGHT_SUN, (d,) * 3, matrix=cs.look_at(L, (0, 0, 0)), use_shadow=0,
                    use_rsm=0)
    sc["lights"] = np.array(b.lights, dtype=np.float32)
    r = core.render(sc, {"width": 4, "height": 4, "aa_samples": 1, "indirect": 0})
    return r["combined"][..., :3].mean(axis=(0, 1)), r


@pytest.mark.parametrize("view_deg", [0.0, 60.0])
@pytest.mark.parametrize("roughness", [0.5, 1.0])
def test_white_furnace(roughness, view_deg):
    """Energy, to the furnace's quadrature: a white Glossy BSDF with Multiscatter GGX
    reflects all the light (Cycles' compensation makes its albedo 1), without it less; 4.x's
    white Principled dielectric over its diffuse reflects all of it (the layering takes from
    the diffuse what the specular reflects); none more than all."""
    glossy = dict(spec_model=core.SPEC_GLOSSY_4, roughness=roughness)
    single, _ = furnace(core.bsdf_row(**glossy), view_deg, base=(0.0, 0.0, 0.0))
    multi, _ = furnace(core.bsdf_row(multiscatter=True, **glossy), view_deg, base=(0.0, 0.0, 0.0))
    principled, _ = furnace(core.bsdf_row(spec_model=core.SPEC_PRINCIPLED_4, roughness=roughness,
                                          multiscatter=True), view_deg)
    print(f"furnace r {roughness} view {view_deg}: single {single[0]:.4f} multi {multi[0]:.4f} "
          f"principled {principled[0]:.4f}")
    assert single[0] < multi[0]
    np.testing.assert_allclose(multi, 1.0, atol=0.02)
    np.testing.assert_allclose(principled, 1.0, atol=0.02)


@pytest.mark.parametrize("spec_model", [core.SPEC_PRINCIPLED_3, core.SPEC_PRINCIPLED_4,
                                        core.SPEC_GLOSSY_3, core.SPEC_GLOSSY_4])
@pytest.mark.parametrize("roughness", [0.0, 1e-3, 0.1, 0.5, 1.0])
def test_grazing_and_clamped_roughness_stay_finite(spec_model, roughness):
    """Light and view 0.1 degree off the plane, every roughness from the mirror (no light:
    Cycles does not evaluate one) to 1: finite and non-negative; at roughness 0 the lobe
    adds nothing."""
    for metallic, multiscatter in ((0.0, False), (1.0, True)):
        row = core.bsdf_row(core.DIFFUSE_BURLEY if spec_model == core.SPEC_PRINCIPLED_3 else 0,
                            roughness, spec_model, metallic=metallic, multiscatter=multiscatter)
        sc, b = plane(core.DIFFUSE_LAMBERT, 0.5, 89.9)
        sc["mat_bsdf"] = row[None]
        b.light(core.LIGHT_SUN, (3.0,) * 3, matrix=cs.look_at(direction(89.9, 180.0), (0, 0, 0)))
        sc["lights"] = np.array(b.lights, dtype=np.float32)
        r = core.render(sc, SMALL)
        for name in ("combined", "glossy_direct", "glossy_color", "direct", "albedo"):
            assert np.isfinite(r[name]).all() and (r[name] >= 0).all(), name
        if roughness == 0.0:
            assert r["glossy_direct"].max() == 0.0


def test_diffuse_only_materials_skip_the_specular_work():
    """Principled materials of roughness 1 and no specular (4.x: Specular IOR Level 0), and
    rows without a specular lobe: the plan shades no specular, the pixels are those without
    mat_bsdf, the glossy planes are black."""
    sc = cs.cornell_box("spot")
    settings = {"width": 48, "height": 48, "indirect": 1, "samples": 64}
    plain = core.render(sc, settings)
    rows = np.stack([core.bsdf_row(roughness=1.0, spec_model=core.SPEC_PRINCIPLED_4, specular=0.0),
                     core.bsdf_row(), core.bsdf_row(spec_model=core.SPEC_GLOSSY_4, tint=(0, 0, 0))])
    r = core.render(dict(sc, mat_bsdf=rows), settings)
    assert r["stats"]["plan_specular"] == 0 and plain["stats"]["plan_specular"] == 0
    for name in ("combined", "direct", "indirect", "albedo"):
        assert np.array_equal(plain[name], r[name]), name
    assert r["glossy_direct"].max() == 0.0 and r["glossy_color"].max() == 0.0
    rows[0] = core.bsdf_row(roughness=0.5, spec_model=core.SPEC_PRINCIPLED_4)
    assert core.render(dict(sc, mat_bsdf=rows), settings)["stats"]["plan_specular"] == 1


def test_metal_bounces_nothing():
    """A room all of metal (4.x's Principled, Metallic 1): no diffuse, so neither the RSMs'
    bounce nor the further bounces' points carry any light (specular in the bounce is not
    rendered); its direct light is the highlights alone."""
    sc = cs.cornell_box("spot")
    rows = np.stack([core.bsdf_row(roughness=0.4, spec_model=core.SPEC_PRINCIPLED_4,
                                   metallic=1.0)] * 3)
    r = core.render(dict(sc, mat_bsdf=rows), {"width": 48, "height": 48, "indirect": 1,
                                               "samples": 64, "bounces": 4, "force_all": 1})
    assert r["indirect"].max() == 0.0 and r["direct"].max() == 0.0 and r["albedo"].max() == 0.0
    assert r["glossy_direct"].max() > 0.0
    assert np.array_equal(r["combined"][..., :3], r["glossy_direct"] + r["emission"])
