"""One bounce from Reflective Shadow Maps, in the C core alone: flux, convergence, stability."""

import numpy as np
import pytest

from rsm_render import core
import core_scenes as cs
import figure_table


def rel_rmse(img, ref):
    return float(np.sqrt(np.mean((img - ref) ** 2)) / np.mean(ref))


def test_spot_rsm_flux_equals_flux_into_the_cone_times_albedo():
    # A spot of power P sends I * 2 pi (1 - cos(size/2)) W into its cone (I = P / 4 pi); a large
    # plane facing it reflects albedo times that.
    P, albedo, size = 1000.0, 0.5, np.radians(90.0)
    sc = cs.plane_under_point(P, 1.0, albedo=albedo, size=100.0, light_type=core.LIGHT_SPOT,
                              spot_size=size, spot_blend=0.0)
    r = core.render(sc, {"width": 8, "height": 8, "map_size": 256})
    flux = np.array(r["plan"][0]["rsm_flux"])
    expect = albedo * P / (4 * np.pi) * 2 * np.pi * (1 - np.cos(size / 2))
    err = float(np.max(np.abs(flux / expect - 1.0)))
    msg = figure_table.check("core/spot_flux", "max_rel_err", "core", err)
    assert not msg, msg


def test_sun_rsm_flux_is_irradiance_times_covered_area():
    # An orthographic sun map over a plane: sum of texel flux = albedo * E * (area it covers).
    b = cs.SceneBuilder()
    m = b.material((0.5,) * 3)
    b.quad((-1, -1, 0), (2, 0, 0), (0, 2, 0), m)
    b.light(core.LIGHT_SUN, (3.0,) * 3, matrix=cs.look_at((0, 0, 1), (0, 0, 0)))
    sc = b.scene(cs.orthographic((0, 0, 5), (0, 0, 0), 2.0, clip=(0.1, 10)))
    r = core.render(sc, {"width": 16, "height": 16, "map_size": 128})
    # The camera sees the whole 2 x 2 m plane, so the map covers all of it (4 m^2).
    np.testing.assert_allclose(r["plan"][0]["rsm_flux"], 0.5 * 3.0 * 4.0, rtol=0.01)


@pytest.mark.parametrize("weighting", [0, 2], ids=["uniform", "mixture"])
@pytest.mark.parametrize("visibility", [0, 2], ids=["unoccluded", "every-sample-traced"])
@pytest.mark.parametrize("light", ["spot", "sun"])
def test_gather_converges_to_the_sum_over_all_texels(light, visibility, weighting, request):
    # With the radius covering the whole map, the importance-sampled estimate approaches the
    # brute-force sum over every texel as the sample count grows, error ~ 1/sqrt(N): without
    # visibility, and with every sample's segment traced (the brute force then traces every
    # texel's).
    sc = cs.cornell_box(light=light, ceiling=(light != "sun"))
    base = {"width": 24, "height": 24, "aa_samples": 1, "map_size": 32, "radius": 1.5,
            "interpolation": 0, "visibility": visibility, "weighting": weighting}
    ref = core.render(sc, dict(base, brute_force=1, weighting=0), outputs=["indirect"])["indirect"]
    assert np.isfinite(ref).all() and ref.mean() > 0
    errors = []
    for n in (16, 64, 256, 1024):
        img = core.render(sc, dict(base, samples=n), outputs=["indirect"])["indirect"]
        errors.append(rel_rmse(img, ref))
    print(light, "rel RMSE vs brute force for N = 16, 64, 256, 1024:", errors)
    assert all(b < a for a, b in zip(errors, errors[1:]))
    # 1/sqrt(N) predicts a factor 8 from 16 to 1024 samples; the stratified pattern does better.
    for metric, value in (("final_rel_rmse", errors[-1]), ("reduction", errors[0] / errors[-1])):
        msg = figure_table.check(f"core/convergence/{request.node.callspec.id}", metric, "core",
                                 value, bound="upper" if metric == "final_rel_rmse" else "lower")
        assert not msg, msg


def test_paper_weighting_against_the_brute_force_sum():
    # The paper's xi1^2 weight (scaled to be exact for a constant integrand) weights a texel by
    # 3/2 r/R of what it should, r its distance from the receiver's projection: near texels,
    # which give most of the bounce, count less, so its mean falls short of the brute-force
    # sum over all texels by the measured share (the consistent weight's is ~1).
    # Without visibility: the figure is the weighting's, not the resampled visibility's noise.
    sc = cs.cornell_box()
    s = {"width": 24, "height": 24, "aa_samples": 1, "map_size": 32, "interpolation": 0,
         "visibility": 0}
    ref = core.render(sc, dict(s, brute_force=1), outputs=["indirect"])["indirect"]
    paper = core.render(sc, dict(s, weighting=1), outputs=["indirect"])["indirect"]
    assert np.isfinite(paper).all()
    ratio = float(paper.mean() / ref.mean())
    print("paper weighting: mean / brute-force mean =", ratio)
    msg = figure_table.check("core/paper_weighting", "mean_ratio", "core", ratio)
    assert not msg, msg


def test_receiver_touching_a_lit_surface_stays_finite_and_bounded():
    # A box standing on a lit floor: texels and receivers meet at the seam (d -> 0).
    b = cs.SceneBuilder()
    white = b.material((1.0, 1.0, 1.0))
    b.quad((-2, -2, 0), (4, 0, 0), (0, 4, 0), white, subdivide=4)
    b.box((-0.3, -0.3, 0.0), (0.3, 0.3, 0.6), white)
    b.light(core.LIGHT_SPOT, (500.0,) * 3, position=(0.6, -0.6, 1.5),
            spot_size=np.radians(120.0), spot_blend=0.1)
    sc = b.scene(cs.perspective((1.5, -1.5, 0.8), (0, 0, 0.2), fov_deg=60.0))
    r = core.render(sc, {"width": 96, "height": 96})
    for name in ("combined", "direct", "indirect"):
        assert np.isfinite(r[name]).all(), name
    # Each texel is bounded by Phi_p / (pi r_p^2): no firefly may exceed the brightest direct
    # pixel; and the bounce is there, as much of the image as measured (tests/figures.json).
    assert r["indirect"].max() < r["direct"].max()
    assert 0.0 < r["stats"]["interpolated_share"] <= 1.0
    share = float(r["indirect"].mean() / r["direct"].mean())
    print("contact: indirect max / direct max", r["indirect"].max() / r["direct"].max(),
          "indirect mean / direct mean", share)
    msg = figure_table.check("core/contact", "indirect_over_direct_mean", "core", share)
    assert not msg, msg


def _floor_form_factor(h, x0, half, depth, n=4000):
    """The form factor from a point (x0, 0, h) of a wall (normal +y) to the floor rectangle
    [-half, half] x [0, depth] at z = 0: (1/pi) int cos_w cos_f / r^2 dA with cos_w = y/r,
    cos_f = h/r. The integral over x is in closed form (int du / (u^2 + a^2)^2), the one over y
    by the trapezoid rule on a grid dense near the wall."""
    y = np.concatenate([[0.0], np.geomspace(1e-7, depth, n)])
    a2 = y ** 2 + h ** 2
    a = np.sqrt(a2)

    def primitive(u):
        return u / (2 * a2 * (u ** 2 + a2)) + np.arctan(u / a) / (2 * a ** 3)

    f = y * h * (primitive(half - x0) - primitive(-half - x0)) / np.pi
    return float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(y)))


@pytest.mark.parametrize("gather", ["every-texel", "sampled"])
def test_bounce_where_a_wall_meets_a_lit_floor(gather):
    # A 4 x 4 m floor lit by a sun straight above, and a wall standing on its edge that the sun
    # grazes (no direct light). The wall's irradiance is the floor's exitance times the form
    # factor, which tends to 1/2 at the foot of the wall: the floor fills a quarter of its sky.
    # A texel taken as a point or a disk gives nothing there (the floor's texels lie in the
    # wall's horizon as seen from its foot); the near-field window integrates each texel's
    # footprint. Heights from an eighth of a shadow-map texel (1.56 cm) to six texels.
    E_sun, rho_f, rho_w, half, depth = 10.0, 0.8, 0.5, 2.0, 4.0
    b = cs.SceneBuilder()
    floor, wall = b.material((rho_f,) * 3), b.material((rho_w,) * 3)
    b.quad((-half, 0, 0), (2 * half, 0, 0), (0, depth, 0), floor)
    b.quad((-half, 0, 0), (0, 0, 2.0), (2 * half, 0, 0), wall)
    b.light(core.LIGHT_SUN, (E_sun,) * 3, matrix=cs.look_at((0, 2, 10), (0, 2, 0), up=(0, 1, 0)))
    W, hw = 64, 2.6
    # An orthographic camera looking 45 degrees down at the wall, seeing the whole scene (so the
    # sun's map covers the whole floor); moved so that its middle row of pixel centres meets the
    # wall at height h.
    forward = np.array((0.0, -1.0, -1.0)) / np.sqrt(2.0)
    v_mid = -hw + (W // 2 + 0.5) * 2 * hw / W
    settings = {"width": W, "height": W, "aa_samples": 1, "interpolation": 0, "visibility": 0}
    if gather == "every-texel":
        settings["brute_force"] = 1
    else:
        settings["samples"] = 1600
    worst = 0.0
    for h in (0.002, 0.005, 0.01, 0.02, 0.04, 0.1):
        up = np.array((0.0, np.sqrt(0.5), -np.sqrt(0.5)))
        up = -up if up[2] < 0 else up  # the camera's y axis, for up = +z
        eye = np.array((0.0, 0.0, h)) - forward * 3.0 - up * v_mid
        sc = b.scene(cs.orthographic(tuple(eye), tuple(eye + forward), hw, clip=(0.01, 20.0),
                                     up=(0, 0, 1)))
        row = core.render(sc, settings, outputs=["indirect"])["indirect"][W // 2]
        columns = [i for i in range(W) if abs(-hw + (i + 0.5) * 2 * hw / W) < 1.0]
        rsm = np.mean([row[i].mean() for i in columns])
        exact = np.mean([rho_w / np.pi * rho_f * E_sun *
                         _floor_form_factor(h, -hw + (i + 0.5) * 2 * hw / W, half, depth)
                         for i in columns])
        print(f"{gather}: wall at {100 * h:.1f} cm: bounce {rsm:.4f}, exact {exact:.4f}, "
              f"ratio {rsm / exact:.4f}")
        assert np.isfinite(row).all()
        worst = max(worst, abs(rsm / exact - 1.0))
    msg = figure_table.check(f"core/wall_meets_lit_floor/{gather}", "max_rel_err", "core", worst)
    assert not msg, msg


def test_indirect_off_builds_no_rsm_and_adds_nothing():
    sc = cs.cornell_box()
    r = core.render(sc, {"width": 32, "height": 32, "indirect": 0})
    assert r["plan"][0]["rsm_views"] == 0 and "indirect light off" in r["plan"][0]["reason"]
    assert r["stats"]["gather_samples"] == 0
    assert not r["indirect"].any()


def test_interpolation_matches_full_gather_closely():
    # The coarse grid is reused only where surfaces agree: the image stays close to the fully
    # gathered one, for a fraction of its texel evaluations. The uniform, unoccluded gather: the
    # per-pixel gather's own noise (more with the mixture's or the sampled visibility's) would
    # otherwise stand in the comparison.
    sc = cs.cornell_box()
    s = {"width": 128, "height": 128, "aa_samples": 2, "weighting": 0, "visibility": 0}
    full = core.render(sc, dict(s, interpolation=0))
    interp = core.render(sc, dict(s, interpolation=1))
    figures = {"rel_rmse": rel_rmse(interp["indirect"], full["indirect"]),
               "interpolated_share": interp["stats"]["interpolated_share"],
               "gather_share": interp["stats"]["gather_samples"] / full["stats"]["gather_samples"]}
    print("interpolation:", figures)
    failures = [m for m in (figure_table.check("core/interpolation", k, "core", v)
                            for k, v in figures.items()) if m]
    assert not failures, "\n".join(failures)
