"""Shading normals (Normal Map, Bump) and alpha in the C core alone (csrc/rsm_surface.c): exact
answers on planes under a sun, the holes an alpha of 0 makes (pixel-identical to the scene
without the surface, for the camera, the shadows and the RSM), the shadow an alpha of 0.5
halves, stability where the normal turns to grazing, and the core's refusals."""

import numpy as np
import pytest

from rsm_render import core
import core_scenes as cs
import figure_table
from test_core_programs import Asm

ALBEDO = 0.8
SUN = 3.0


def _plane_scene(tilt_sun_deg=0.0):
    """A 20 m plane at z = 0 with UVs over it, a sun (tilted about +y by tilt_sun_deg from
    straight down), an orthographic camera looking straight down."""
    b = cs.SceneBuilder()
    m = b.material((ALBEDO,) * 3)
    b.quad((-10, -10, 0), (20, 0, 0), (0, 20, 0), m)
    t = np.radians(tilt_sun_deg)
    b.light(core.LIGHT_SUN, (SUN,) * 3, matrix=cs.look_at((np.sin(t), 0, np.cos(t)), (0, 0, 0)))
    sc = b.scene(cs.orthographic((0, 0, 5), (0, 0, 0), 1.0, clip=(0.1, 10.0)))
    sc["uvs"] = sc["positions"][:, :2] / 20.0 + 0.5
    return sc


def _encode(n):
    n = np.asarray(n, dtype=np.float64)
    return tuple((n / np.linalg.norm(n) + 1.0) / 2.0)


SETTINGS = {"width": 32, "height": 32, "indirect": 0}


@pytest.mark.parametrize("tangent", [(1, 0, 0, 1), (0, 1, 0, -1)])
@pytest.mark.parametrize("tilt_deg", [20.0, 55.0])
def test_constant_tangent_normal_tilts_as_a_tilted_plane(tangent, tilt_deg):
    """A constant tangent-space normal (sin t, 0, cos t) in the frame (T, B = sign N x T, N)
    lights the plane as the sun tilted by t the other way does the plain plane, exactly; for
    tangent +y with sign -1, B = -(z x y) = +x, so the map's y carries the tilt."""
    t = np.radians(tilt_deg)
    T = np.array(tangent[:3], dtype=np.float64)
    B = tangent[3] * np.cross((0, 0, 1), T)
    # The world normal wanted: tilted by t toward +x; in the (T, B, N) frame.
    want = np.array([np.sin(t), 0.0, np.cos(t)])
    local = (want @ T, want @ B, want[2])
    sc = _plane_scene()
    sc["tangents"] = np.tile(np.asarray(tangent, dtype=np.float32), (len(sc["positions"]), 1))
    sc["mat_detail"] = core.detail_row(core.NORMAL_TANGENT, normal_color=_encode(local))[None]
    mapped = core.render(sc, SETTINGS)
    tilted = core.render(_plane_scene(tilt_deg), SETTINGS)
    np.testing.assert_allclose(mapped["combined"][..., :3], tilted["combined"][..., :3],
                               rtol=2e-5)
    np.testing.assert_allclose(mapped["combined"][16, 16, 0], ALBEDO / np.pi * SUN * np.cos(t),
                               rtol=2e-5)
    np.testing.assert_allclose(mapped["normal"][16, 16], want, atol=1e-3)


def test_grazing_view_raises_the_normal_as_cycles():
    """Seen straight down, a normal tilted by 55 degrees would mirror the view below the plane:
    Cycles 3.x raises it toward the plane's normal until the mirrored view is 0.01 above it
    (2 n.z^2 - 1 = 0.01), keeping its azimuth; the light follows that normal."""
    sc = _plane_scene()
    sc["tangents"] = np.tile(np.float32([1, 0, 0, 1]), (len(sc["positions"]), 1))
    t = np.radians(55.0)
    sc["mat_detail"] = core.detail_row(core.NORMAL_TANGENT, terminator=core.TERMINATOR_3X,
                                       normal_color=_encode((np.sin(t), 0, np.cos(t))))[None]
    r = core.render(sc, SETTINGS)
    nz = np.sqrt(0.505)
    np.testing.assert_allclose(r["normal"][16, 16], (np.sqrt(1 - nz * nz), 0, nz), atol=1e-4)
    np.testing.assert_allclose(r["combined"][16, 16, 0], ALBEDO / np.pi * SUN * nz, rtol=1e-4)


def test_world_space_normal_and_strength():
    """A World-space map gives its colour's direction; Strength 0 gives back the surface's
    normal, in either blend of the strength."""
    sc = _plane_scene()
    want = np.array([0.3, -0.2, 0.9])
    sc["mat_detail"] = core.detail_row(core.NORMAL_WORLD, normal_color=_encode(want))[None]
    r = core.render(sc, SETTINGS)
    np.testing.assert_allclose(r["normal"][16, 16], want / np.linalg.norm(want), atol=1e-3)
    plain = core.render(_plane_scene(), SETTINGS)
    sc["tangents"] = np.tile(np.float32([1, 0, 0, 1]), (len(sc["positions"]), 1))
    for mix in (False, True):
        sc["mat_detail"] = core.detail_row(core.NORMAL_TANGENT, normal_strength=0.0,
                                           normal_color=_encode(want), strength_mix=mix)[None]
        r = core.render(sc, SETTINGS)
        np.testing.assert_allclose(r["combined"], plain["combined"], rtol=1e-6)


def test_object_space_normal_turns_with_the_object():
    """An Object-space map's colour is turned by the object's normal transform (its row's
    matrix, any scale): here a quarter turn about z of an object scaled by 3."""
    sc = _plane_scene()
    c = np.array([0.4, 0.1, 0.9])
    turn = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    sc["mat_detail"] = core.detail_row(core.NORMAL_OBJECT, normal_color=_encode(c),
                                       object_matrix=3.0 * turn)[None]
    r = core.render(sc, SETTINGS)
    want = turn @ (c / np.linalg.norm(c))
    np.testing.assert_allclose(r["normal"][16, 16], want, atol=1e-3)


def _height_texture(scene, height, size=64):
    """Adds a linear REPEAT texture of an (size, size) height field as texture 0."""
    rgb = np.repeat(np.asarray(height, dtype=np.float32).reshape(-1, 1), 3, axis=1)
    scene["textures"] = core.texture_row(0, size, size)[None]
    scene["tex_pixels"] = rgb


@pytest.mark.parametrize("step", [0.0, 0.1, 1.0])
def test_bump_of_a_ramp_tilts_the_normal(step):
    """A Bump over a height that rises linearly in u by 0.9 over the texture, on a plane whose
    u spans 20 m: slope 0.9 / 20 x distance, so the normal tilts by that against the slope
    (toward -x); inverted, toward +x. The same whether the slope is taken from the texture's
    own differences (step 0) or over a tenth of the view's pixel or a whole one, as Cycles
    takes it. Read away from the wrap of the repeating ramp."""
    size, distance = 64, 8.0
    u = (np.arange(size) + 0.5) / size
    for invert in (False, True):
        sc = _plane_scene()
        _height_texture(sc, np.tile(u, (size, 1)) * 0.9)
        d = -distance if invert else distance
        sc["mat_detail"] = core.detail_row(core.NORMAL_BUMP, normal_texture=0, bump_distance=d,
                                           bump_step=step)[None]
        r = core.render(sc, SETTINGS)
        slope = 0.9 * d / 20.0
        want = np.array([-slope, 0.0, 1.0]) / np.hypot(slope, 1.0)
        np.testing.assert_allclose(r["normal"][16, 16], want, atol=2e-3)


def _card_scene(alpha=None, card=True, alpha_texture=None, camera_sees_card=True,
                radius=0.0):
    """A floor, a box on it and (card) a 2 m square card 1 m above (within the box's height, so
    that the scene's bounds, to which the lights' maps are fitted, are the same without it),
    under a spot and a sun;
    material 1 is the card's, with `alpha` (None: no mat_detail at all) or an alpha texture
    ((n, n) array) over it."""
    b = cs.SceneBuilder()
    m = b.material((ALBEDO,) * 3)
    mc = b.material((0.5, 0.6, 0.7))
    b.quad((-10, -10, 0), (20, 0, 0), (0, 20, 0), m)
    b.box((1.2, 1.2, 0), (2, 2, 1.5), m)  # taller than the card: the same scene bounds
    if card:
        b.quad((-1, -1, 1), (2, 0, 0), (0, 2, 0), mc)
    b.light(core.LIGHT_SPOT, (500.0,) * 3, position=(0.3, 0.2, 4.0), spot_size=2.0,
            radius=radius)
    b.light(core.LIGHT_SUN, (SUN,) * 3, matrix=cs.look_at((0.0, 0.0, 1.0), (0, 0, 0)),
            radius=radius)
    sc = b.scene(cs.perspective((3, -4, 5), (0, 0, 0)))
    n_v = len(sc["positions"])
    sc["uvs"] = np.zeros((n_v, 2), np.float32)
    if card:
        sc["uvs"][-4:] = sc["positions"][-4:, :2] / 2.0 + 0.5
    if alpha is not None:
        sc["mat_detail"] = np.stack([core.detail_row(), core.detail_row(
            alpha=alpha, alpha_texture=-1 if alpha_texture is None else 0)])
    if alpha_texture is not None:
        n = alpha_texture.shape[0]
        sc["textures"] = core.texture_row(0, n, n, interpolation=core.TEX_CLOSEST)[None]
        sc["tex_pixels"] = np.ones((n * n, 3), np.float32)
        sc["tex_alpha_offset"] = np.zeros(1, np.int32)
        sc["tex_alpha"] = np.asarray(alpha_texture, np.float32).reshape(-1)
    if not camera_sees_card:
        sc["mat_flags"] = np.array([0, core.MAT_CAMERA_HIDDEN], np.int32)
    return sc


PLANES = ("combined", "direct", "indirect", "depth", "normal", "shadow", "albedo")


@pytest.mark.parametrize("radius", [0.0, 0.1])
def test_alpha_zero_is_no_surface(radius):
    """A card of alpha 0 (a constant, or an alpha texture of zeros) leaves every plane of the
    image as it is without the card: the camera sees through it, it casts no shadow (hard:
    the exact test; soft: the filtered map), the RSM's texels see past it and the bounce's
    visibility rays pass it."""
    settings = {"width": 64, "height": 64, "indirect": 1, "bounces": 1}
    without = core.render(_card_scene(alpha=1.0, card=False, radius=radius), settings)
    for scene in (_card_scene(alpha=0.0, radius=radius),
                  _card_scene(alpha=1.0, alpha_texture=np.zeros((4, 4)), radius=radius)):
        r = core.render(scene, settings)
        for name in PLANES:
            assert np.array_equal(r[name], without[name]), name


def test_no_detail_and_opaque_detail_are_the_same_render():
    """mat_detail rows that perturb nothing and are opaque render the very pixels of a scene
    without mat_detail (the plan skips every test for them)."""
    settings = {"width": 48, "height": 48, "indirect": 1}
    a = core.render(_card_scene(alpha=None), settings)
    b = core.render(_card_scene(alpha=1.0), settings)
    for name in PLANES:
        assert np.array_equal(a[name], b[name]), name


def _under_card(r, sc, half=0.8):
    """The floor pixels in the (camera-hidden) card's shadow: floor points with |x|, |y| < half
    (the sun is straight down)."""
    depth = r["depth"]
    h, w = depth.shape
    cam = sc["camera"]
    m = np.asarray(cam["to_world"])
    left, right, bottom, top = cam["plane"]
    xs = left + (right - left) * (np.arange(w) + 0.5) / w
    ys = bottom + (top - bottom) * (np.arange(h) + 0.5) / h
    X, Y = np.meshgrid(xs, ys)
    d = np.stack([X, Y, -np.ones_like(X)], -1) @ m[:3, :3].T
    t = -m[2, 3] / d[..., 2]
    p = m[:3, 3] + d * t[..., None]
    return (np.abs(p[..., 0]) < half) & (np.abs(p[..., 1]) < half)


def test_alpha_half_halves_the_shadow():
    """A card of alpha 0.5, unseen by the camera, over a floor under a sun straight down (the
    spot off): the floor beneath it gets half the sun's light (the exact shadow test lets
    1 - alpha through)."""
    settings = {"width": 64, "height": 64, "indirect": 0, "aa_samples": 4}
    def sun_only(sc):
        sc["lights"] = sc["lights"][1:]
        return sc
    half = core.render(sun_only(_card_scene(alpha=0.5, camera_sees_card=False)), settings)
    none = core.render(sun_only(_card_scene(alpha=0.0, camera_sees_card=False)), settings)
    mask = _under_card(none, _card_scene())
    assert mask.sum() > 100
    ratio = half["direct"][mask].mean() / none["direct"][mask].mean()
    assert ratio == pytest.approx(0.5, abs=0.01)


def test_alpha_texture_casts_its_pattern():
    """A 4 x 4 checker of alpha 0 and 1 on the card, camera-hidden, the sun straight down: the
    floor beneath is lit where the cell's alpha is 0 and dark where it is 1: half the light on
    the whole, and most pixels either dark or lit (the cells' edges are the rest)."""
    checker = (np.add.outer(np.arange(4), np.arange(4)) % 2).astype(np.float32)
    settings = {"width": 192, "height": 192, "indirect": 0}
    sc = _card_scene(alpha=1.0, alpha_texture=checker, camera_sees_card=False)
    sc["lights"] = sc["lights"][1:]
    r = core.render(sc, settings)
    mask = _under_card(r, _card_scene(), half=0.99)  # the whole card: 8 cells of each
    lit = ALBEDO / np.pi * SUN
    direct = r["direct"][mask].mean(axis=-1)
    assert direct.mean() / lit == pytest.approx(0.5, abs=0.03)
    dark, bright = (direct < 0.02 * lit).mean(), (direct > 0.98 * lit).mean()
    assert dark > 0.35 and bright > 0.35, (dark, bright)


def test_alpha_camera_share_and_threads():
    """The camera sees a card of alpha 0.3 in 0.3 of its samples (the hashed test), and the
    image is the same for any thread count."""
    settings = {"width": 64, "height": 64, "indirect": 1, "aa_samples": 16}
    sc = _card_scene(alpha=0.3)
    one = core.render(sc, dict(settings, threads=1))
    many = core.render(sc, dict(settings, threads=3))
    for name in PLANES:
        assert np.array_equal(one[name], many[name]), name
    opaque = core.render(_card_scene(alpha=1.0), settings)
    gone = core.render(_card_scene(alpha=0.0), settings)
    # The albedo pass: the card's (0.5, 0.6, 0.7) against the floor's 0.8, in the card's pixels.
    changed = np.abs(opaque["albedo"] - gone["albedo"]).max(axis=-1) > 0.05
    share = ((one["albedo"] - gone["albedo"])[changed] /
             (opaque["albedo"] - gone["albedo"])[changed]).mean()
    assert share == pytest.approx(0.3, abs=0.02)


@pytest.mark.parametrize("terminator", [core.TERMINATOR_NONE, core.TERMINATOR_3X,
                                        core.TERMINATOR_4X])
@pytest.mark.parametrize("color", [(1.0, 0.5, 0.5), (0.5, 0.5, 0.0), (0.5, 0.5, 0.5),
                                   (0.0, 1.0, 0.5001)])
def test_grazing_and_flipped_normals_are_finite_and_bounded(color, terminator):
    """Normal maps whose normal lies in the surface, points into it, or is zero (the colour of
    a zero vector: it falls back to the surface's normal): every plane finite, the light no
    more than a surface facing the lights would get, with the bounce on; with each version's
    treatment near the terminator."""
    sc = _card_scene(alpha=None)
    n_v = len(sc["positions"])
    sc["tangents"] = np.tile(np.float32([1, 0, 0, 1]), (n_v, 1))
    sc["mat_detail"] = np.stack([core.detail_row(core.NORMAL_TANGENT, normal_color=color,
                                                 terminator=terminator)] * 2)
    r = core.render(sc, {"width": 48, "height": 48, "indirect": 1, "bounces": 2})
    for name in PLANES:
        assert np.isfinite(r[name]).all(), name
    bound = core.render(_card_scene(alpha=None), {"width": 48, "height": 48, "indirect": 1,
                                                   "bounces": 2})["combined"][..., :3].max()
    assert r["combined"][..., :3].max() <= 1.5 * bound + 1e-6
    norms = np.linalg.norm(r["normal"], axis=-1)
    assert (norms <= 1.0 + 1e-4).all()


@pytest.mark.parametrize("step", [0.0, 1.0])
def test_bump_with_huge_distance_stays_finite(step):
    """A Bump of distance 1e6 over a noisy height: finite, unit normals, bounded light."""
    rng = np.random.default_rng(1)
    sc = _plane_scene(30.0)
    _height_texture(sc, rng.random((64, 64)))
    sc["mat_detail"] = core.detail_row(core.NORMAL_BUMP, normal_texture=0, bump_distance=1e6,
                                       bump_step=step,
                                       terminator=core.TERMINATOR_4X)[None]
    r = core.render(sc, SETTINGS)
    assert np.isfinite(r["combined"]).all() and np.isfinite(r["normal"]).all()
    assert r["combined"][..., :3].max() <= ALBEDO / np.pi * SUN * 1.0001


def _set(column, value):
    """Sets mat_detail[0].column to value."""
    return lambda d: d.__setitem__((0, core.DETAIL_COLUMNS.index(column)), value)


@pytest.mark.parametrize("field, value, words", [
    ("mat_detail", _set("normal_space", 7), "mat_detail[0].normal_space"),
    ("mat_detail", _set("alpha", 1.5), "mat_detail[0].alpha"),
    ("mat_detail", _set("terminator", 0.5), "mat_detail[0].terminator"),
    ("mat_detail", _set("bump_step", -1.0), "mat_detail[0].bump_step"),
    ("mat_detail", _set("normal_strength", np.nan), "mat_detail[0].normal_strength"),
    ("mat_detail", _set("normal_texture", 3), "mat_detail[0].normal_texture"),
    ("tangents", lambda t: t.__setitem__((2, 3), np.inf), "tangents[2]"),
])
def test_refuses_bad_detail(field, value, words):
    sc = _plane_scene()
    sc["tangents"] = np.tile(np.float32([1, 0, 0, 1]), (len(sc["positions"]), 1))
    sc["mat_detail"] = core.detail_row(core.NORMAL_TANGENT)[None]
    value(sc[field])
    with pytest.raises(ValueError, match=words.replace("[", r"\[").replace("]", r"\]")):
        core.render(sc, SETTINGS)


def test_refuses_missing_tangents_and_bad_alpha_planes():
    sc = _card_scene(alpha=1.0, alpha_texture=np.ones((4, 4)))
    del sc["tex_alpha_offset"]
    with pytest.raises(ValueError, match=r"mat_detail\[1\].alpha_texture = 0 has no alpha plane"):
        core.render(sc, SETTINGS)
    sc = _plane_scene()
    sc["mat_detail"] = core.detail_row(core.NORMAL_TANGENT)[None]
    with pytest.raises(ValueError, match="no tangents"):
        core.render(sc, SETTINGS)
    sc = _card_scene(alpha=1.0, alpha_texture=np.ones((4, 4)))
    sc["tex_alpha"] = sc["tex_alpha"][:10]
    with pytest.raises(ValueError, match="tex_alpha_offset"):
        core.render(sc, SETTINGS)
    sc = _card_scene(alpha=1.0, alpha_texture=np.ones((4, 4)))
    sc["tex_alpha"][3] = -0.5
    with pytest.raises(ValueError, match=r"tex_alpha\[3\]"):
        core.render(sc, SETTINGS)
    sc = _card_scene(alpha=1.0, alpha_texture=np.ones((4, 4)))
    sc["tangents"] = np.zeros((3, 4), np.float32)
    with pytest.raises(ValueError, match="tangents has 3 rows"):
        core.render(sc, SETTINGS)


# ------------------------------------------------------------------ the program's outputs

def _with_program(sc, material, words, n_materials):
    """Gives material `material` of sc the program `words` (the others none), reading the
    scene's UVs as its UV map 0."""
    offsets = np.full(n_materials, -1, np.int32)
    offsets[material] = 0
    sc["mat_program"] = offsets
    sc["program"] = words
    sc["prog_uvs"] = np.asarray(sc["uvs"], np.float32)[None]
    return sc


def _image_program(output, vector=None, height=False):
    """UV -> (vector(asm, uv)) -> IMAGE of texture 0, its Alpha ('alpha') or its Color
    ('normal'; the luminance repeated, as the add-on compiles a Bump's Height, where height)
    as the program's output."""
    asm = Asm()
    uv = asm.op("UV", None, 0)
    color, alpha = asm.op("IMAGE", None, None, 0, uv if vector is None else vector(asm, uv))
    if output == "alpha":
        return asm.words(alpha=alpha)
    if height:
        color = asm.op("SPLAT", None, asm.op("LUMA", None, color))
    return asm.words(normal=color)


def test_program_alpha_is_the_direct_alpha_texture():
    """A card whose alpha is the program's (UV -> Image Texture's Alpha, its alpha plane)
    renders the very pixels of the same card with the texture as its alpha texture: camera,
    shadows, RSM and bounce alike."""
    checker = (np.add.outer(np.arange(4), np.arange(4)) % 2).astype(np.float32) * 0.7 + 0.1
    settings = {"width": 64, "height": 64, "indirect": 1, "bounces": 1, "aa_samples": 4}
    direct = _card_scene(alpha=0.9, alpha_texture=checker)
    program = _with_program(_card_scene(alpha=0.9, alpha_texture=checker), 1,
                            _image_program("alpha"), 2)
    program["mat_detail"][1, core.DETAIL_COLUMNS.index("alpha_texture")] = core.DETAIL_PROGRAM
    a, b = core.render(direct, settings), core.render(program, settings)
    for name in PLANES:
        assert np.array_equal(a[name], b[name]), name


def test_program_alpha_through_a_mapping_tiles_the_mask():
    """A 2 x 2 alpha checker read through a Mapping that scales the UVs by 3 casts the very
    shadow of the 6 x 6 checker read straight (3 u x 2 and 6 u fall in the same cells here);
    read without the Mapping, it casts another."""
    def cells(n):
        return (np.add.outer(np.arange(n), np.arange(n)) % 2).astype(np.float32)
    settings = {"width": 128, "height": 128, "indirect": 0}

    def scale(asm, uv):
        zero, three = asm.const(0.0, 0.0, 0.0), asm.const(3.0, 3.0, 1.0)
        return asm.op("MAPPING", None, "POINT", uv, zero, zero, three)

    def tiled(vector):
        sc = _with_program(_card_scene(alpha=1.0, alpha_texture=cells(2),
                                       camera_sees_card=False), 1,
                           _image_program("alpha", vector), 2)
        sc["mat_detail"][1, core.DETAIL_COLUMNS.index("alpha_texture")] = core.DETAIL_PROGRAM
        return core.render(sc, settings)
    direct = core.render(_card_scene(alpha=1.0, alpha_texture=cells(6),
                                     camera_sees_card=False), settings)
    mapped, unmapped = tiled(scale), tiled(None)
    for name in PLANES:
        assert np.array_equal(direct[name], mapped[name]), name
    assert not np.array_equal(direct["direct"], unmapped["direct"])
    mask = _under_card(direct, _card_scene(), half=0.99)
    lit = mapped["direct"][mask].mean(axis=-1)
    assert 0.3 < (lit < 0.5 * lit.max()).mean() < 0.7  # the checker's shadow is there


def test_program_normal_map_is_the_direct_texture():
    """A tangent-space Normal Map whose colour is the program's (UV -> Image Texture) renders
    the very pixels of the texture read straight."""
    rng = np.random.default_rng(3)
    sc = _plane_scene(25.0)
    sc["tangents"] = np.tile(np.float32([1, 0, 0, 1]), (len(sc["positions"]), 1))
    n = rng.normal(size=(8 * 8, 3)) * (0.4, 0.4, 0.0) + (0, 0, 1)
    sc["textures"] = core.texture_row(0, 8, 8)[None]
    sc["tex_pixels"] = ((n / np.linalg.norm(n, axis=-1, keepdims=True) + 1) / 2).astype(np.float32)
    sc["mat_detail"] = core.detail_row(core.NORMAL_TANGENT, normal_texture=0,
                                       terminator=core.TERMINATOR_4X)[None]
    direct = core.render(sc, SETTINGS)
    sc = _with_program(sc, 0, _image_program("normal"), 1)
    sc["mat_detail"][0, core.DETAIL_COLUMNS.index("normal_texture")] = core.DETAIL_PROGRAM
    program = core.render(sc, SETTINGS)
    for name in ("combined", "normal", "direct"):
        assert np.array_equal(direct[name], program[name]), name
    assert np.abs(direct["normal"][..., 0]).max() > 0.1  # the map does tilt the normal


def _bump_pair(height, step, distance=8.0):
    """The renders of a plane whose Bump reads `height` ((64, 64)) as a texture straight and
    as the program's height (the texture's luminance, repeated)."""
    sc = _plane_scene(20.0)
    _height_texture(sc, height)
    sc["mat_detail"] = core.detail_row(core.NORMAL_BUMP, normal_texture=0,
                                       bump_distance=distance, bump_step=step)[None]
    direct = core.render(sc, SETTINGS)
    sc = _with_program(sc, 0, _image_program("normal", height=True), 1)
    sc["mat_detail"][0, core.DETAIL_COLUMNS.index("normal_texture")] = core.DETAIL_PROGRAM
    return direct, core.render(sc, SETTINGS)


@pytest.mark.parametrize("step", [0.0, 0.1, 1.0])
def test_program_bump_of_a_ramp_tilts_the_normal(step):
    """A Bump whose height is the program's, over the view's pixel (a tenth, a whole one) or,
    without it (step 0), over offsets along the triangle's edges: the ramp's slope, as the
    height texture read straight gives (test_bump_of_a_ramp_tilts_the_normal)."""
    u = (np.arange(64) + 0.5) / 64
    direct, program = _bump_pair(np.tile(u, (64, 1)) * 0.9, step)
    slope = 0.9 * 8.0 / 20.0
    want = np.array([-slope, 0.0, 1.0]) / np.hypot(slope, 1.0)
    np.testing.assert_allclose(program["normal"][16, 16], want, atol=2e-3)
    np.testing.assert_allclose(program["normal"][16, 16], direct["normal"][16, 16], atol=2e-3)


@pytest.mark.parametrize("step", [0.1, 1.0])
def test_program_bump_is_the_direct_bump(step):
    """Over the view's pixel, the program's height and the texture read straight are taken at
    the same offsets (the program's by barycentric weights, the texture's by UV gradients): the
    same normals and light over a noisy height, but for the offsets' rounding."""
    height = np.random.default_rng(4).random((64, 64)) * 0.05
    direct, program = _bump_pair(height, step)
    assert np.abs(direct["normal"][..., 0]).max() > 0.05  # the noise does tilt the normal
    case = f"core/program_bump/{step:g}"
    failures = [figure_table.check(case, metric, "core",
                                   np.abs(program[plane] - direct[plane]).max())
                for metric, plane in (("max_normal_diff", "normal"),
                                      ("max_combined_diff", "combined"))]
    assert not any(failures), failures


def test_refuses_program_columns_without_the_program_output():
    sc = _card_scene(alpha=1.0)
    sc["mat_detail"][1, core.DETAIL_COLUMNS.index("alpha_texture")] = core.DETAIL_PROGRAM
    with pytest.raises(ValueError, match=r"mat_detail\[1\].alpha_texture = -2 .* no program"):
        core.render(sc, SETTINGS)
    sc = _with_program(_card_scene(alpha=1.0, alpha_texture=np.ones((2, 2))), 1,
                       _image_program("alpha"), 2)
    sc["mat_detail"][1, core.DETAIL_COLUMNS.index("normal_space")] = core.NORMAL_WORLD
    sc["mat_detail"][1, core.DETAIL_COLUMNS.index("normal_texture")] = core.DETAIL_PROGRAM
    with pytest.raises(ValueError, match=r"normal_texture = -2 .* its normal output"):
        core.render(sc, SETTINGS)
    sc["mat_detail"][1, core.DETAIL_COLUMNS.index("normal_texture")] = -3
    with pytest.raises(ValueError, match=r"normal_texture = -3 is not -1, -2"):
        core.render(sc, SETTINGS)
