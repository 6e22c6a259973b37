"""Hard cases stay numerically stable: every test asserts finite output and a bound or an
invariant, through the core's Python binding (no Blender)."""

import numpy as np
import pytest

from rsm_render import core
import core_scenes as cs
import figure_table

COL = {name: i for i, name in enumerate(core.LIGHT_COLUMNS)}
SMALL = {"width": 48, "height": 48, "aa_samples": 4}


def rel_rmse(img, ref):
    return float(np.sqrt(np.mean((img - ref) ** 2)) / np.mean(ref))


def all_finite(result):
    return all(np.isfinite(result[k]).all() for k in
               ("combined", "direct", "indirect", "emission", "albedo", "normal", "depth", "shadow"))


def scaled(scene, s, power_scale):
    """The scene with every length times s and light power times power_scale."""
    sc = dict(scene)
    sc["positions"] = np.asarray(scene["positions"], dtype=np.float64) * s
    lights = np.array(scene["lights"], dtype=np.float64)
    lights[:, COL["pos_x"]:COL["pos_x"] + 3] *= s
    for name in ("radius", "size_x", "size_y"):
        if not np.all(lights[:, COL["type"]] == core.LIGHT_SUN) or name != "radius":
            lights[:, COL[name]] *= s
    lights[:, COL["power_r"]:COL["power_r"] + 3] *= power_scale
    sc["lights"] = lights
    cam = dict(scene["camera"])
    m = np.array(cam["to_world"], dtype=np.float64)
    m[:3, 3] *= s
    cam["to_world"] = m
    cam["clip"] = tuple(np.asarray(cam["clip"]) * s)
    if cam["ortho"]:
        cam["plane"] = tuple(np.asarray(cam["plane"]) * s)
    sc["camera"] = cam
    return sc


@pytest.mark.parametrize("light", ["spot", "point", "area", "sun"])
def test_scale_invariance(light):
    # Lengths x s and point/spot/area power x s^2 (a sun keeps its irradiance): the same image
    # but for float32 rounding, which moves samples a little (the figures print with -s); a
    # length left unscaled somewhere would be off by a power of 1000.
    base = cs.cornell_box(light=light, ceiling=(light != "sun"))
    ref = core.render(base, SMALL)["combined"][..., :3]
    for s in (1e-3, 1e3):
        r = core.render(scaled(base, s, 1.0 if light == "sun" else s * s), SMALL)
        assert all_finite(r)
        img = r["combined"][..., :3]
        print(light, s, "rel RMSE", rel_rmse(img, ref), "mean ratio", img.mean() / ref.mean())
        assert rel_rmse(img, ref) < 0.01, s
        assert img.mean() == pytest.approx(ref.mean(), rel=0.002), s


@pytest.mark.parametrize("height", [1e-4, 1e-2])
def test_light_a_hair_above_a_surface(height):
    # The foot radiance is still rho/pi * P/(4 pi h^2), however small h; the bounce stays finite.
    sc = cs.plane_under_point(1000.0, height, size=4.0)
    sc["camera"] = cs.orthographic((0, 0, 1), (0, 0, 0), 4 * height, clip=(0.01, 2.0))
    r = core.render(sc, {"width": 33, "height": 33, "aa_samples": 1})
    assert all_finite(r)
    expect = 0.8 / np.pi * 1000.0 / (4 * np.pi * height**2)
    assert r["direct"][16, 16].mean() == pytest.approx(expect, rel=0.01)
    assert r["indirect"].max() < r["direct"].max()


def test_light_inside_a_closed_box_lights_nothing_outside():
    # A closed box hovering over a floor with a point light inside.
    b = cs.SceneBuilder()
    white = b.material((0.8, 0.8, 0.8))
    b.quad((-5, -5, 0), (10, 0, 0), (0, 10, 0), white)
    b.box((-0.5, -0.5, 0.5), (0.5, 0.5, 1.5), white)
    b.light(core.LIGHT_POINT, (1000.0,) * 3, position=(0.0, 0.0, 1.0))
    sc = b.scene(cs.perspective((3, -3, 2), (0, 0, 0.5), fov_deg=50))
    r = core.render(sc, SMALL)
    assert all_finite(r)
    # Direct light cannot pass the walls: only the shadow test stands between (no acne allowed).
    assert r["direct"].max() < 1e-6
    # The bounce has no visibility (the method's documented leak), but stays bounded by what the
    # texels hold: an interior texel never lights an outside receiver more than the brightest
    # interior surface is lit directly (E at 0.5 m: P/(4 pi 0.25)).
    bound = 0.8 / np.pi * 1000.0 / (4 * np.pi * 0.25)
    assert r["indirect"].max() < bound


def test_camera_inside_an_object_sees_its_unlit_inside():
    b = cs.SceneBuilder()
    white = b.material((0.8, 0.8, 0.8))
    b.box((-1, -1, -1), (1, 1, 1), white)
    b.light(core.LIGHT_SUN, (5.0,) * 3, matrix=cs.look_at((1, 1, 3), (0, 0, 0)))
    sc = b.scene(cs.perspective((0, 0, 0), (0, 1, 0), fov_deg=90))
    r = core.render(sc, SMALL)
    assert all_finite(r)
    assert r["combined"][..., :3].max() < 1e-6       # the sun cannot get in
    assert (r["depth"] < 2.0).all()                  # every pixel sees a wall


def test_grazing_light_and_view():
    # A plane lit and seen exactly edge-on: no light, no NaN.
    b = cs.SceneBuilder()
    white = b.material((0.8, 0.8, 0.8))
    b.quad((-1, -1, 0), (2, 0, 0), (0, 2, 0), white)
    b.light(core.LIGHT_SUN, (3.0,) * 3, matrix=cs.look_at((0, -1, 0), (0, 0, 0)))
    sc = b.scene(cs.perspective((0, -3, 0), (0, 0, 0), fov_deg=40))
    r = core.render(sc, SMALL)
    assert all_finite(r)
    assert r["combined"][..., :3].max() < 1e-6
    # Nearly grazing: finite, and below the cosine law's value at that angle.
    angle = np.radians(89.0)
    b.lights = []
    b.light(core.LIGHT_SUN, (3.0,) * 3,
            matrix=cs.look_at((0, -np.sin(angle), np.cos(angle)), (0, 0, 0)))
    sc = b.scene(cs.orthographic((0, 0, 2), (0, 0, 0), 0.5, clip=(0.1, 5)))
    r = core.render(sc, SMALL)
    assert all_finite(r)
    np.testing.assert_allclose(r["direct"], 0.8 / np.pi * 3.0 * np.cos(angle), rtol=0.02)


def test_degenerate_triangles_change_nothing():
    # Zero-area, sliver and duplicate-vertex triangles added to a scene leave its image as it was.
    base = cs.cornell_box()
    sc = dict(base)
    pos = np.asarray(base["positions"], dtype=np.float32)
    extra = np.array([[0.2, 0.3, 0.4], [0.2, 0.3, 0.4], [0.2, 0.3, 0.4],      # a point
                      [-0.5, 0.9, 0.2], [0.5, 0.9, 0.2], [0.0, 0.9, 0.2],     # collinear
                      [-0.5, 0.95, 1.0], [0.5, 0.95, 1.0], [0.5, 0.95, 1.0]],  # repeated vertex
                     dtype=np.float32)
    sc["positions"] = np.concatenate([pos, extra])
    sc["normals"] = np.concatenate([base["normals"], np.zeros((9, 3))])  # zero: face normal
    n = len(pos)
    sc["triangles"] = np.concatenate([base["triangles"], np.arange(n, n + 9).reshape(3, 3)])
    sc["tri_material"] = np.concatenate([base["tri_material"], [0, 0, 0]])
    a = core.render(base, SMALL)
    r = core.render(sc, SMALL)
    assert all_finite(r)
    assert rel_rmse(r["combined"][..., :3], a["combined"][..., :3]) < 1e-3


def test_triangles_crossing_the_camera_and_light_near_planes():
    # A floor that runs under the camera and a wall that passes through the spot light itself.
    b = cs.SceneBuilder()
    white = b.material((0.8, 0.8, 0.8))
    b.quad((-10, -10, 0), (20, 0, 0), (0, 20, 0), white)
    b.quad((0, -10, 0), (0, 20, 0), (0, 0, 10), white)   # the plane x = 0 contains the light
    b.light(core.LIGHT_SPOT, (800.0,) * 3, position=(0, 0, 1.5), spot_size=np.radians(120))
    sc = b.scene(cs.perspective((0.5, -2, 0.01), (0.5, 5, 0.01), fov_deg=90, clip=(0.05, 50)))
    r = core.render(sc, SMALL)
    assert all_finite(r)
    assert r["direct"].max() > 0
    lit = r["direct"][..., 0]
    # The floor right under the light is no brighter than at the foot: E <= I / h^2.
    assert lit.max() <= 0.8 / np.pi * 800 / (4 * np.pi) / 1.5**2 * 1.01


@pytest.mark.parametrize("energy", [1e-6, 1e6])
def test_extreme_energies_scale_linearly(energy):
    # The numbers must scale; whether a microwatt's bounce is worth a gather is the plan's
    # business (tests/test_core_plan.py), so nothing is pruned here.
    # With every gather sample's visibility traced the image is a continuous function of the
    # light's power and scales to float precision. The default visibility draws the samples it
    # traces from a running sum of their contributions, and a draw that lands within float
    # rounding of a boundary can go to the neighbouring sample when every contribution is
    # rounded anew: a few pixels in 10^4 move by a share of their bounce, the rest scale.
    base = cs.cornell_box(power=1.0)
    sc = dict(base)
    lights = np.array(base["lights"], dtype=np.float64)
    lights[:, COL["power_r"]:COL["power_r"] + 3] *= energy
    sc["lights"] = lights
    for visibility in (2, 1):
        settings = dict(SMALL, prune_radiance=0.0, visibility=visibility)
        ref = core.render(base, settings)["combined"][..., :3] * energy
        r = core.render(sc, settings)
        assert all_finite(r)
        img = r["combined"][..., :3]
        tol = 1e-4 * np.abs(ref) + 1e-7 * ref.max()
        off = np.abs(img - ref) > tol
        if visibility == 2:
            assert not off.any(), f"{off.sum()} values do not scale"
        else:
            assert off.mean() <= 1e-3, f"{off.sum()} of {off.size} values do not scale"
            assert abs(img.mean() / ref.mean() - 1.0) <= 1e-4


@pytest.mark.parametrize("albedo", [0.0, 1.0])
def test_extreme_albedo(albedo):
    base = cs.cornell_box()
    sc = dict(base)
    sc["mat_albedo"] = np.full_like(np.asarray(base["mat_albedo"], dtype=np.float32), albedo)
    r = core.render(sc, SMALL)
    assert all_finite(r)
    if albedo == 0.0:
        assert r["combined"][..., :3].max() == 0.0
        assert r["plan"][0]["rsm_flux"] == (0.0, 0.0, 0.0)
    else:
        assert r["indirect"].max() > 0 and r["indirect"].max() < 10 * r["direct"].max()


@pytest.mark.parametrize("settings", [
    {"map_size": 1, "shadow_map_size": 1},
    {"samples": 1},
    {"map_size": 8192, "shadow_map_size": 8192, "samples": 16, "width": 16, "height": 16,
     "aa_samples": 1},
], ids=["maps-1", "samples-1", "maps-max"])
def test_extreme_settings_stay_finite_and_bounded(settings, request):
    base = cs.cornell_box()
    ref = core.render(base, dict(SMALL, width=settings.get("width", 48),
                                 height=settings.get("height", 48)))
    r = core.render(base, dict(SMALL, **settings))
    assert all_finite(r)
    # Whatever the maps and samples, the bounce's mean stays near the defaults' (tests/figures.json:
    # both bounds, so that a bounce gone black fails as much as one that explodes).
    ratio = float(r["indirect"].mean() / ref["indirect"].mean())
    print(request.node.callspec.id, "indirect mean / defaults' =", ratio)
    msg = figure_table.check(f"core/extreme_settings/{request.node.callspec.id}",
                             "indirect_mean_ratio", "core", ratio)
    assert not msg, msg


@pytest.mark.parametrize("light", ["spot", "sun", "point"])
def test_moving_the_light_a_little_changes_the_image_a_little(light):
    # No jumps from texel snapping or clamps: a 1 mm step (1 mrad for the sun) changes the image
    # far less than a 10 cm one (the figures print with -s).
    base = cs.cornell_box(light=light, ceiling=(light != "sun"))
    ref = core.render(base, SMALL)["combined"][..., :3]

    def moved(step):
        sc = dict(base)
        lights = np.array(base["lights"], dtype=np.float64)
        if light == "sun":  # tilt the direction by `step` radians about x
            d = lights[0, COL["dir_x"]:COL["dir_x"] + 3]
            c, s = np.cos(step), np.sin(step)
            lights[0, COL["dir_x"]:COL["dir_x"] + 3] = (d[0], c * d[1] - s * d[2], s * d[1] + c * d[2])
        else:
            lights[0, COL["pos_x"]] += step
        sc["lights"] = lights
        img = core.render(sc, SMALL)["combined"][..., :3]
        return float(np.mean(np.abs(img - ref)) / ref.mean())

    small, large = moved(1e-3), moved(1e-1)
    print(light, "mean change for a small step", small, "for a large one", large)
    assert small < 0.01
    assert small < 0.1 * large


def test_indirect_never_exceeds_the_flux_the_texels_hold():
    # With albedo <= 1, the power the visible floor receives by the bounce is at most the flux
    # reflected by the RSM's texels; the share it receives is the measured one
    # (tests/figures.json), so a bounce scaled wrong fails too.
    b = cs.SceneBuilder()
    white = b.material((1.0, 1.0, 1.0))
    b.quad((-1, -1, 0), (2, 0, 0), (0, 2, 0), white)          # floor, seen from above
    b.quad((-1, 1, 0), (2, 0, 0), (0, 0, 2), white)           # a wall at y = 1, lit by the spot
    b.light(core.LIGHT_SPOT, (1000.0,) * 3, matrix=cs.look_at((0, 0, 1.0), (0, 1, 1.0)),
            spot_size=np.radians(120))
    sc = b.scene(cs.orthographic((0, 0, 3), (0, 0, 0), 1.0, clip=(0.1, 5)))
    r = core.render(sc, {"width": 64, "height": 64, "aa_samples": 1, "interpolation": 0})
    assert all_finite(r)
    E = np.pi * r["indirect"][..., 0]             # L = rho/pi E with rho = 1
    received = E.sum() * (2.0 / 64) ** 2          # W over the 2 x 2 m floor
    held = r["plan"][0]["rsm_flux"][0]
    assert 0 < received <= held
    msg = figure_table.check("core/flux_received", "received_over_held", "core", received / held)
    assert not msg, msg
