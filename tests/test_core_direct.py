"""Direct light from the C core alone (no Blender): analytic scenes with exact answers."""

import numpy as np
import pytest

from rsm_render import core
import core_scenes as cs
import figure_table

ALBEDO = 0.8


def centre(img, r=1):
    h, w = img.shape[:2]
    return img[h // 2 - r:h // 2 + r, w // 2 - r:w // 2 + r, :3].mean()


def test_point_light_foot_radiance_is_analytic():
    # L = rho/pi * P/(4 pi h^2) at the foot of the light (blender.md: 5.065 for P=1000, h=2).
    P, h = 1000.0, 2.0
    r = core.render(cs.plane_under_point(P, h), {"width": 64, "height": 64, "indirect": 0})
    expect = ALBEDO / np.pi * P / (4 * np.pi * h * h)
    err = float(np.max(np.abs(np.asarray(centre(r["combined"])) / expect - 1.0)))
    msg = figure_table.check("core/point_foot", "max_rel_err", "core", err)
    assert not msg, msg


@pytest.mark.parametrize("light_type", [core.LIGHT_POINT, core.LIGHT_SPOT])
def test_inverse_square_and_cosine_off_the_foot(light_type):
    # Along the plane, E = I cos(theta) / d^2 = I h / d^3: check a pixel 1 m from the foot.
    P, h = 1000.0, 2.0
    sc = cs.plane_under_point(P, h, light_type=light_type, spot_size=np.radians(170.0),
                              spot_blend=0.0)
    r = core.render(sc, {"width": 64, "height": 64, "indirect": 0, "aa_samples": 1})
    img = r["combined"]
    # The camera sees x in [-1, 1]; pixel column 48 is centred at x = (48.5/64)*2-1.
    x = (48.5 / 64) * 2 - 1
    d = np.hypot(x, h)
    expect = ALBEDO / np.pi * P / (4 * np.pi) * h / d**3
    assert img[31:33, 48, :3].mean() == pytest.approx(expect, rel=0.005)


def test_sun_irradiance():
    # A sun's energy is irradiance facing the light: pixel = rho/pi * E (blender.md: 0.764).
    b = cs.SceneBuilder()
    m = b.material((ALBEDO,) * 3)
    b.quad((-10, -10, 0), (20, 0, 0), (0, 20, 0), m)
    b.light(core.LIGHT_SUN, (3.0,) * 3, matrix=cs.look_at((0, 0, 1), (0, 0, 0)))
    sc = b.scene(cs.orthographic((0, 0, 5), (0, 0, 0), 1.0, clip=(0.1, 10)))
    r = core.render(sc, {"width": 32, "height": 32, "indirect": 0})
    assert centre(r["combined"]) == pytest.approx(ALBEDO / np.pi * 3.0, rel=0.005)


def test_area_light_far_field_and_one_sidedness():
    # A small square area light of power P 2 m above: E ~ P/(4 d^2) (Cycles' L = P/(4A)),
    # blender.md measures 62 W/m^2 for P = 1000 W. Turned over, it lights nothing.
    P, h = 1000.0, 2.0
    sc = cs.plane_under_point(P, h, light_type=core.LIGHT_AREA, size_x=0.01, size_y=0.01)
    r = core.render(sc, {"width": 32, "height": 32, "indirect": 0})
    assert centre(r["combined"]) == pytest.approx(ALBEDO / np.pi * P / (4 * h * h), rel=0.005)
    up = cs.look_at((0, 0, h), (0, 0, 2 * h))
    sc["lights"] = core.light_row(core.LIGHT_AREA, (P,) * 3, matrix=up, size_x=0.01,
                                  size_y=0.01)[None]
    r = core.render(sc, {"width": 32, "height": 32, "indirect": 0})
    assert r["combined"][..., :3].max() == 0.0


def test_area_light_near_field_is_exact():
    # Right under a square light of side a at height h, E = L * 4 * F with the exact form factor
    # of a square seen on axis: E = 4 L atan(a^2 / (4 h sqrt(a^2/2 + h^2)))... per Lambert:
    # for a rectangle of half sides (p, q) at distance h, E/L = 4 * (atan-form) below.
    P, h, a = 1000.0, 0.5, 1.0
    sc = cs.plane_under_point(P, h, light_type=core.LIGHT_AREA, size_x=a, size_y=a)
    r = core.render(sc, {"width": 32, "height": 32, "indirect": 0})
    L = P / (4 * a * a)
    p = q = a / 2
    # Irradiance from a p x q corner rectangle, on axis through the corner (Howell's C-11):
    def corner(p, q, h):
        X, Y = p / h, q / h
        return (X / np.sqrt(1 + X * X) * np.arctan(Y / np.sqrt(1 + X * X)) +
                Y / np.sqrt(1 + Y * Y) * np.arctan(X / np.sqrt(1 + Y * Y))) / (2 * np.pi)
    E = 4 * np.pi * L * corner(p, q, h)
    assert centre(r["combined"]) == pytest.approx(ALBEDO / np.pi * E, rel=0.005)


def test_spot_cone_masks_like_cycles():
    # Inside the cone the spot is a point light; beyond the blend it is black; in the blend it
    # follows smoothstep((cos t - cos(s/2)) / ((1 - cos(s/2)) blend)).
    P, h, size, blend = 1000.0, 1.0, np.radians(60.0), 0.5
    sc = cs.plane_under_point(P, h, light_type=core.LIGHT_SPOT, spot_size=size, spot_blend=blend)
    sc["camera"] = cs.orthographic((0, 0, 5), (0, 0, 0), 1.0, clip=(0.1, 10))
    r = core.render(sc, {"width": 128, "height": 128, "indirect": 0, "aa_samples": 1})
    img = r["combined"][..., 0]
    xs = (np.arange(128) + 0.5) / 128 * 2 - 1
    row = img[64]
    theta = np.arctan2(np.abs(xs), h)
    c = np.cos(theta)
    ch = np.cos(size / 2)
    t = np.clip((c - ch) / ((1 - ch) * blend), 0, 1)
    mask = t * t * (3 - 2 * t)
    expect = ALBEDO / np.pi * P / (4 * np.pi) * c / (h * h + xs * xs)
    expect *= mask
    np.testing.assert_allclose(row, expect, rtol=0.01, atol=1e-3 * expect.max())


def cap_mean_mask(c_axis, half_angle, size, blend, n=400):
    """The spot's mask averaged uniformly in solid angle over the cap of directions of
    half-angle `half_angle` whose centre is at cos `c_axis` to the axis (a dense midpoint rule,
    independent of the core's)."""
    cb = 1.0 - (1.0 - np.cos(half_angle)) * (np.arange(n) + 0.5) / n
    phi = 2 * np.pi * (np.arange(n) + 0.5) / n
    sb = np.sqrt(1 - cb * cb)
    s = np.sqrt(1 - c_axis * c_axis)
    cw = cb[:, None] * c_axis + sb[:, None] * np.cos(phi)[None, :] * s
    ch = np.cos(size / 2)
    t = np.clip((cw - ch) / ((1 - ch) * blend), 0, 1) if blend > 0 else (cw > ch).astype(float)
    return float(np.mean(np.where(cw > ch, t * t * (3 - 2 * t), 0.0)))


@pytest.mark.parametrize("blend", [0.0, 0.1])
def test_spot_with_a_radius_masks_each_ray_of_its_sphere(blend):
    # Cycles samples a spot's sphere and masks each sampled ray by its own direction: a point
    # near the cone's edge sees part of the sphere inside the cone, the rest outside. The
    # image along a row through the edge follows the point light's falloff times the mask
    # averaged over the cap of directions toward the sphere.
    P, h, size, radius = 1000.0, 1.0, np.radians(60.0), 0.15
    sc = cs.plane_under_point(P, h, light_type=core.LIGHT_SPOT, spot_size=size,
                              spot_blend=blend, radius=radius, use_shadow=0)
    sc["camera"] = cs.orthographic((0, 0, 5), (0, 0, 0), 1.0, clip=(0.1, 10))
    r = core.render(sc, {"width": 128, "height": 128, "indirect": 0, "aa_samples": 1})
    row = r["combined"][64, :, 0]
    xs = (np.arange(128) + 0.5) / 128 * 2 - 1
    d = np.sqrt(h * h + xs * xs)
    c = h / d
    mask = np.array([cap_mean_mask(ci, np.arcsin(radius / di), size, blend) for ci, di in zip(c, d)])
    expect = ALBEDO / np.pi * P / (4 * np.pi) * c / (d * d) * mask
    # The edge at x = tan(30 deg) = 0.577 m is blurred over about +-0.15 m: the mask is neither
    # 0 nor 1 on several pixels each side, where the unblurred mask would be.
    edge = (mask > 0.05) & (mask < 0.95)
    assert edge.sum() >= 8
    np.testing.assert_allclose(row, expect, rtol=0.01, atol=2e-3 * expect.max())


def test_shadow_of_a_box_is_dark_and_penumbra_widens_with_radius():
    b = cs.SceneBuilder()
    m = b.material((ALBEDO,) * 3)
    b.quad((-5, -5, 0), (10, 0, 0), (0, 10, 0), m)
    b.box((-0.25, -0.25, 0.5), (0.25, 0.25, 0.6), m)  # a floating slab casts a shadow at the centre
    b.light(core.LIGHT_POINT, (1000.0,) * 3, position=(0, 0, 2.0), radius=0.0)
    sc = b.scene(cs.orthographic((0, 0, 0.4), (0, 0, 0), 1.0, clip=(0.01, 10)))
    # The camera is below the slab, looking down on the floor.
    settings = {"width": 64, "height": 64, "indirect": 0}
    hard = core.render(sc, settings)["shadow"]
    assert hard[28:36, 28:36].max() < 1e-3  # umbra
    assert hard[0:4, 0:4].min() == 1.0      # lit
    sc["lights"][0, core.LIGHT_COLUMNS.index("radius")] = 0.3
    soft = core.render(sc, settings)["shadow"]
    partial = lambda im: float(np.mean((im > 0.05) & (im < 0.95)))  # noqa: E731
    # The share of pixels in the penumbra, hard and soft, is the measured one.
    print("penumbra share: hard", partial(hard), "soft", partial(soft))
    assert partial(soft) > 2 * partial(hard)
    failures = [m for m in (figure_table.check("core/penumbra", f"partial_share_{k}", "core", v)
                            for k, v in (("hard", partial(hard)), ("soft", partial(soft)))) if m]
    assert not failures, "\n".join(failures)


def test_same_pixels_for_any_thread_count():
    sc = cs.cornell_box()
    a = core.render(sc, {"width": 96, "height": 96, "threads": 1})
    b = core.render(sc, {"width": 96, "height": 96, "threads": 2})
    c = core.render(sc, {"width": 96, "height": 96, "threads": 7})
    for name in ("combined", "direct", "indirect", "normal", "depth", "shadow"):
        assert np.array_equal(a[name], b[name]), name
        assert np.array_equal(a[name], c[name]), name


def test_rows_bottom_to_top_and_not_mirrored():
    # A small emissive square in the upper left of the view must land in the upper-left corner
    # of the image, which (row 0 at the bottom) is the last rows, first columns.
    b = cs.SceneBuilder()
    m = b.material((0.0,) * 3, emission=(1.0, 0.5, 0.25))
    b.quad((-0.9, 0.5, 0), (0.4, 0, 0), (0, 0.4, 0), m)
    sc = b.scene(cs.orthographic((0, 0, 5), (0, 0, 0), 1.0, clip=(0.1, 10)))
    img = core.render(sc, {"width": 20, "height": 20, "indirect": 0})["combined"]
    lit = img[..., 0] > 0.5
    ys, xs = np.nonzero(lit)
    assert ys.min() >= 14 and xs.max() <= 6
    assert img[ys[0], xs[0], :3] == pytest.approx((1.0, 0.5, 0.25))


def test_spot_cos_falloff_of_blender_3():
    # Cycles before 4.0 multiplied a spot's intensity by cos(angle to its axis); measured in
    # Blender 3.4 at 40 degrees off the axis: spot / point = 0.766 = cos 40 degrees.
    P, h = 1000.0, 1.0
    common = dict(light_type=core.LIGHT_SPOT, spot_size=np.radians(170.0), spot_blend=0.0)
    settings = {"width": 64, "height": 64, "aa_samples": 1}  # one sample at each pixel centre
    plain = core.render(cs.plane_under_point(P, h, **common), settings)
    tilted = core.render(cs.plane_under_point(P, h, spot_cos=1, **common), settings)
    xs = (np.arange(64) + 0.5) / 64 * 2 - 1
    ratio = tilted["direct"][32, :, 0] / plain["direct"][32, :, 0]
    np.testing.assert_allclose(ratio, h / np.hypot(xs, h), rtol=1e-3)  # float: 1.2e-4 seen
