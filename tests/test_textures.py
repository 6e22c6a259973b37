"""Image textures and colour attributes: the core's sampling (analytic, no Blender), then the
export from both Blenders (a textured plane's pixels are albedo(texel) / pi x E exactly), and a
textured room against Cycles.
"""

import math
import os
import shutil
import tempfile

import numpy as np
import pytest

import blender_harness as bh
import core_scenes as cs
import feature_harness as fh
import render_report
from rsm_render import core

SUN = 3.0
# The checker of feature_scenes.CHECKER (3 x 2 texels, 8-bit values, rows from the bottom).
CHECKER = np.array([
    [(0.9, 0.2, 0.1), (0.1, 0.8, 0.3), (0.2, 0.3, 0.9)],
    [(1.0, 1.0, 0.2), (0.5, 0.5, 0.5), (0.05, 0.6, 0.8)],
])


def srgb_to_linear(c):
    c = np.asarray(c, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _plane_scene(texture, extension, interpolation, uv_lo=-0.5, uv_hi=1.5, albedo=(1.0, 1.0, 1.0),
                 colors=None, flags=0):
    """A 2 m plane at z = 0 with UVs from uv_lo to uv_hi, a sun of 3 W/m^2 straight down and an
    orthographic camera that sees exactly the plane."""
    b = cs.SceneBuilder()
    m = b.material(albedo)
    b.quad((-1, -1, 0), (2, 0, 0), (0, 2, 0), m)
    b.light(core.LIGHT_SUN, (SUN,) * 3, radius=0.0)
    sc = b.scene(cs.orthographic((0, 0, 5), (0, 0, 0), 1.0, clip=(0.1, 10.0)))
    # quad corners in order: (s, t) = (0,0), (0,1), (1,0), (1,1) with s along x, t along y
    st = np.array([(0, 0), (0, 1), (1, 0), (1, 1)], dtype=np.float64)
    sc["uvs"] = uv_lo + (uv_hi - uv_lo) * st
    h, w = texture.shape[:2]
    sc["textures"] = core.texture_row(0, w, h, extension, interpolation)[None]
    sc["tex_pixels"] = texture.reshape(-1, 3)
    sc["mat_texture"] = [0]
    if colors is not None:
        sc["colors"] = colors
    sc["mat_flags"] = [flags]
    return sc


def _pixel_uv(res, uv_lo=-0.5, uv_hi=1.5):
    c = (np.arange(res) + 0.5) / res
    u, v = np.meshgrid(uv_lo + (uv_hi - uv_lo) * c, uv_lo + (uv_hi - uv_lo) * c)
    return u, v


def _closest_reference(texture, u, v, extension):
    h, w = texture.shape[:2]
    i, j = np.floor(u * w).astype(int), np.floor(v * h).astype(int)
    if extension == core.TEX_REPEAT:
        out = texture[j % h, i % w]
    elif extension == core.TEX_EXTEND:
        out = texture[np.clip(j, 0, h - 1), np.clip(i, 0, w - 1)]
    else:
        inside = (u >= 0) & (u <= 1) & (v >= 0) & (v <= 1)
        out = texture[np.clip(j, 0, h - 1), np.clip(i, 0, w - 1)] * inside[..., None]
    return out


SETTINGS = dict(width=40, height=40, aa_samples=1, indirect=0)


@pytest.mark.parametrize("extension", [core.TEX_REPEAT, core.TEX_EXTEND, core.TEX_CLIP])
def test_closest_texture_is_texel_over_pi_times_irradiance(extension):
    tex = CHECKER.astype(np.float32)
    sc = _plane_scene(tex, extension, core.TEX_CLOSEST)
    img = core.render(sc, SETTINGS, outputs=["combined", "albedo"])
    u, v = _pixel_uv(40)
    expected = _closest_reference(tex, u, v, extension)
    # 40 pixels over 2 UV units: pixel centres never fall on a texel edge.
    np.testing.assert_allclose(img["albedo"], expected, atol=1e-6)
    np.testing.assert_allclose(img["combined"][..., :3], expected * SUN / math.pi, rtol=1e-5,
                               atol=1e-6)


@pytest.mark.parametrize("extension", [core.TEX_REPEAT, core.TEX_EXTEND, core.TEX_CLIP])
def test_linear_texture_is_bilinear_between_texel_centres(extension):
    tex = CHECKER.astype(np.float32)
    h, w = tex.shape[:2]
    sc = _plane_scene(tex, extension, core.TEX_LINEAR)
    albedo = core.render(sc, SETTINGS, outputs=["albedo"])["albedo"]
    u, v = _pixel_uv(40)
    x, y = u * w - 0.5, v * h - 0.5
    i0, j0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = (x - i0)[..., None], (y - j0)[..., None]

    def at(i, j):
        if extension == core.TEX_REPEAT:
            return tex[j % h, i % w]
        if extension == core.TEX_EXTEND:
            return tex[np.clip(j, 0, h - 1), np.clip(i, 0, w - 1)]
        inside = ((i >= 0) & (i < w) & (j >= 0) & (j < h))[..., None]
        return tex[np.clip(j, 0, h - 1), np.clip(i, 0, w - 1)] * inside

    expected = ((at(i0, j0) * (1 - fx) + at(i0 + 1, j0) * fx) * (1 - fy)
                + (at(i0, j0 + 1) * (1 - fx) + at(i0 + 1, j0 + 1) * fx) * fy)
    if extension == core.TEX_CLIP:
        expected *= ((u >= 0) & (u <= 1) & (v >= 0) & (v <= 1))[..., None]
    np.testing.assert_allclose(albedo, expected, atol=2e-6)


def test_srgb_texture_is_blended_then_decoded():
    """An 8-bit sRGB texture: Cycles blends the stored (encoded) values and decodes after."""
    tex = CHECKER.astype(np.float32)
    linear = _plane_scene(tex, core.TEX_REPEAT, core.TEX_LINEAR)
    encoded = _plane_scene(tex, core.TEX_REPEAT, core.TEX_LINEAR)
    encoded["textures"] = core.texture_row(0, 3, 2, core.TEX_REPEAT, core.TEX_LINEAR,
                                           srgb=True)[None]
    a = core.render(linear, SETTINGS, outputs=["albedo"])["albedo"]
    b = core.render(encoded, SETTINGS, outputs=["albedo"])["albedo"]
    np.testing.assert_allclose(b, srgb_to_linear(a), rtol=1e-5, atol=1e-6)


def test_vertex_colours_multiply_the_albedo_and_texture():
    tex = np.ones((1, 1, 3), dtype=np.float32) * 0.5
    colors = np.array([(1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 1)], dtype=np.float32)
    sc = _plane_scene(tex, core.TEX_REPEAT, core.TEX_CLOSEST, albedo=(0.8, 0.8, 0.8),
                      colors=colors, flags=core.MAT_VERTEX_COLOR)
    albedo = core.render(sc, SETTINGS, outputs=["albedo"])["albedo"].astype(np.float64)
    # Bilinear over the quad's two triangles (a, b, c) and (a, c, d), a = (0,0), b = (0,1),
    # c = (1,1), d = (1,0) in (s, t): at the centre all four corners weigh in through c and a.
    c = (np.arange(40) + 0.5) / 40
    s, t = np.meshgrid(c, c)
    upper = t > s  # triangle (a, b, c): weights a = 1 - t, b = t - s, c = s
    col = np.where(upper[..., None],
                   (1 - t)[..., None] * colors[0] + (t - s)[..., None] * colors[1]
                   + s[..., None] * colors[3],
                   (1 - s)[..., None] * colors[0] + (s - t)[..., None] * colors[2]
                   + t[..., None] * colors[3])
    np.testing.assert_allclose(albedo, 0.4 * col, atol=1e-5)


def test_textured_wall_bleeds_its_colour():
    """The RSM's flux reads the texture: a red-textured wall bounces red light, exactly as a
    red material does."""
    def room(textured):
        sc = cs.cornell_box(light="point")
        if textured:
            # Material 1 (the red wall) becomes white x an all-red texture.
            sc["mat_albedo"] = np.array(sc["mat_albedo"], dtype=np.float32)
            sc["mat_albedo"][1] = 1.0
            n = len(sc["mat_albedo"])
            sc["mat_texture"] = [-1] * n
            sc["mat_texture"][1] = 0
            sc["textures"] = core.texture_row(0, 2, 2)[None]
            sc["tex_pixels"] = np.tile([0.8, 0.1, 0.1], (4, 1))
            sc["uvs"] = np.zeros((len(sc["positions"]), 2))
        return core.render(sc, dict(width=32, height=32, aa_samples=2, samples=64),
                           outputs=["indirect"])["indirect"]
    plain, textured = room(False), room(True)
    assert plain.max() > 0.01
    np.testing.assert_allclose(textured, plain, rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("field, value, message", [
    ("mat_texture", [3], "mat_texture[0] = 3"),
    ("textures", [[0, 4, 2, 0, 0, 0]], "reaches past"),
    ("textures", [[0, 3, 2, 5, 0, 0]], "extension = 5"),
    ("textures", [[0, 3, 2, 0, 2, 0]], "interpolation = 2"),
    ("textures", [[0, 0, 2, 0, 0, 0]], "0 x 2"),
    ("textures", [[0, 3, 2, 0, 0, 2]], "srgb = 2"),
    ("textures", [[-1, 3, 2, 0, 0, 0]], "from offset -1"),
    ("tex_pixels", np.full((6, 3), np.nan), "tex_pixels[0][0] = nan"),
    ("tex_pixels", np.full((6, 3), 1.5), "must be in [0, 1]"),
    ("uvs", np.full((4, 2), np.inf), "uvs[0] = (inf, inf) is not finite"),
    ("uvs", np.zeros((3, 2)), "uvs has 3 rows but the scene has 4 vertices"),
    ("mat_flags", [8], "mat_flags[0] = 8"),
    ("mat_flags", [1], "no colors"),
    ("colors", np.full((4, 3), -0.1), "colors[0][0] = -0.1"),
])
def test_bad_texture_data_is_refused(field, value, message):
    sc = _plane_scene(CHECKER.astype(np.float32), core.TEX_REPEAT, core.TEX_LINEAR)
    sc[field] = value
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("(", r"\(")
                       .replace(")", r"\)")):
        core.render(sc, SETTINGS, outputs=["combined"])


def test_holdout_and_camera_hidden_materials():
    """Holdout: alpha 0 and colour 0 where it is seen; camera-hidden: the floor behind shows,
    and both still cast their shadow."""
    b = cs.SceneBuilder()
    floor = b.material((0.8, 0.8, 0.8))
    hole = b.material((0.8, 0.8, 0.8))
    ghost = b.material((0.8, 0.8, 0.8))
    b.quad((-1, -1, 0), (2, 0, 0), (0, 2, 0), floor)
    b.box((-0.8, -0.2, 0.0), (-0.4, 0.2, 0.4), hole)
    b.box((0.4, -0.2, 0.0), (0.8, 0.2, 0.4), ghost)
    b.light(core.LIGHT_SUN, (SUN,) * 3, radius=0.0,
            matrix=cs.look_at((0.0, -3.0, 3.0), (0, 0, 0)))
    sc = b.scene(cs.orthographic((0, 0, 5), (0, 0, 0), 1.0, clip=(0.1, 10.0)))
    sc["mat_flags"] = [0, core.MAT_HOLDOUT, core.MAT_CAMERA_HIDDEN]
    r = core.render(sc, dict(width=40, height=40, aa_samples=1, indirect=0))
    c = r["combined"]
    # Pixel columns of x = -0.6 (holdout) and 0.6 (hidden), row of y = 0 (the tops).
    row, hole_col, ghost_col = 20, 8, 32
    assert (c[row, hole_col] == 0.0).all()          # colour and alpha 0
    assert r["depth"][row, hole_col] == 1e10 and (r["normal"][row, hole_col] == 0).all()
    lit = 0.8 / math.pi * SUN * math.cos(math.radians(45.0))
    assert c[row, ghost_col, 3] == 1.0 and r["depth"][row, ghost_col] == pytest.approx(5.0)
    # The hidden box still shadows the floor toward -y... the sun comes from -y, so its shadow
    # falls at y > 0.2: rows 25-27 (y = 0.28 .. 0.38) behind each box are dark.
    shadow_rows = slice(25, 27)
    assert c[shadow_rows, ghost_col, :3].max() < 0.01 * lit
    assert c[shadow_rows, hole_col, :3].max() < 0.01 * lit
    assert c[35, 20, :3] == pytest.approx([lit] * 3, rel=1e-4)


# ----------------------------------------------------------------------------- in Blender

PLANES = [("Repeat", core.TEX_REPEAT, True), ("Clip", core.TEX_CLIP, True),
          ("Extend", core.TEX_EXTEND, True), ("NonColor", core.TEX_REPEAT, False)]
COLOR_FACES = np.array([(0.7, 0.2, 0.05), (0.1, 0.3, 0.9)])
POINT_COLORS = [(0.9, 0.1, 0.1), (0.1, 0.9, 0.1), (0.1, 0.1, 0.9), (0.9, 0.9, 0.1)]
TEX_RES = 104  # 10 pixels per metre: a texel is 3 x 5 pixels


def _texel_values(srgb):
    # The 8-bit image Blender keeps: unit_float_to_uchar_clamp, (uchar)(v * 255.0f + 0.5f) in
    # float32 (0.9 becomes 229, not 230).
    f = np.float32
    stored = np.floor(CHECKER.astype(f) * f(255.0) + f(0.5)).astype(np.float64) / 255.0
    return srgb_to_linear(stored) if srgb else stored


def _expected_textured(xy):
    """Expected albedo (H, W, 3) and a mask of the pixels whose whole footprint sees one texel
    (or one face colour) of one plane, from the pixel's world position."""
    half = 0.05  # half a pixel, m
    albedo = np.zeros(xy.shape[:2] + (3,))
    mask = np.zeros(xy.shape[:2], dtype=bool)
    x, y = xy[..., 0], xy[..., 1]
    for k, (_, extension, srgb) in enumerate(PLANES):
        x0 = 2.0 * k
        texels = _texel_values(srgb)
        keys = []
        for dx in (-half, half):
            for dy in (-half, half):
                u = -0.5 + 2.0 * (x + dx - x0) / 1.9
                v = -0.5 + 2.0 * (y + dy) / 1.9
                inside = (x + dx >= x0) & (x + dx <= x0 + 1.9) & (y + dy >= 0) & (y + dy <= 1.9)
                i, j = np.floor(u * 3).astype(int), np.floor(v * 2).astype(int)
                if extension == core.TEX_CLIP:
                    out = (u < 0) | (u > 1) | (v < 0) | (v > 1)
                    i, j = np.where(out, -99, i), np.where(out, -99, j)
                keys.append((inside, i, j))
        same = np.all([ks[0] for ks in keys], axis=0)
        for ks in keys[1:]:
            same &= (ks[1] == keys[0][1]) & (ks[2] == keys[0][2])
        i, j = keys[0][1], keys[0][2]
        if extension == core.TEX_REPEAT:
            value = texels[j % 2, i % 3]
        elif extension == core.TEX_EXTEND:
            value = texels[np.clip(j, 0, 1), np.clip(i, 0, 2)]
        else:
            value = np.where((i == -99)[..., None], 0.0, texels[np.clip(j, 0, 1), np.clip(i, 0, 2)])
        albedo[same] = value[same]
        mask |= same
    # The colour attribute plane: triangle (0, 1, 2) below the diagonal x - 8 = y, the other
    # above it.
    sides = [(x + dx - 8.0) - (y + dy) for dx in (-half, half) for dy in (-half, half)]
    inside = np.all([(x + dx >= 8.0) & (x + dx <= 9.9) & (y + dy >= 0) & (y + dy <= 1.9)
                     for dx in (-half, half) for dy in (-half, half)], axis=0)
    below, above = np.all([d > 0 for d in sides], axis=0), np.all([d < 0 for d in sides], axis=0)
    albedo[inside & below] = COLOR_FACES[0]
    albedo[inside & above] = COLOR_FACES[1]
    mask |= inside & (below | above)
    # The Principled plane: the sRGB checker as on the first plane, 3 m up.
    texels = _texel_values(True)
    keys, inside = [], np.ones(x.shape, dtype=bool)
    for dx in (-half, half):
        for dy in (-half, half):
            u, v = -0.5 + 2.0 * (x + dx) / 1.9, -0.5 + 2.0 * (y + dy - 3.0) / 1.9
            inside &= (x + dx >= 0) & (x + dx <= 1.9) & (y + dy >= 3.0) & (y + dy <= 4.9)
            keys.append((np.floor(u * 3).astype(int), np.floor(v * 2).astype(int)))
    same = inside & np.all([(k[0] == keys[0][0]) & (k[1] == keys[0][1]) for k in keys], axis=0)
    albedo[same] = texels[keys[0][1] % 2, keys[0][0] % 3][same]
    mask |= same
    principled = same
    # The Attribute plane: point colours interpolated over triangles (0, 1, 2) and (0, 2, 3);
    # at a pixel centre (the samples' mean is within a hundredth of a pixel of it).
    pc = np.array(POINT_COLORS)
    s, t = (x - 2.0) / 1.9, (y - 3.0) / 1.9
    inside = np.all([(x + dx >= 2.0) & (x + dx <= 3.9) & (y + dy >= 3.0) & (y + dy <= 4.9)
                     for dx in (-half, half) for dy in (-half, half)], axis=0)
    lower = np.all([(x + dx - 2.0) - (y + dy - 3.0) > 0 for dx in (-half, half)
                    for dy in (-half, half)], axis=0)
    upper = np.all([(x + dx - 2.0) - (y + dy - 3.0) < 0 for dx in (-half, half)
                    for dy in (-half, half)], axis=0)
    # lower: weights of corners 0, 1, 2 are 1 - s, s - t, t; upper: 0, 2, 3 get 1 - t, s, t - s
    low = ((1 - s)[..., None] * pc[0] + (s - t)[..., None] * pc[1] + t[..., None] * pc[2])
    up = ((1 - t)[..., None] * pc[0] + s[..., None] * pc[2] + (t - s)[..., None] * pc[3])
    albedo[inside & lower] = low[inside & lower]
    albedo[inside & upper] = up[inside & upper]
    attribute = inside & (lower | upper)
    return albedo, mask, attribute, principled


@pytest.mark.blender
def test_textured_planes_are_texel_over_pi_times_sun(blender):
    passes, meta = fh.render(blender, "textured_planes", "RSM", TEX_RES,
                             ("use_pass_diffuse_color",))
    albedo, mask, attribute, principled = _expected_textured(fh.pixel_world_xy(meta, TEX_RES))
    image = passes["Combined"][..., :3].astype(np.float64)
    # The Principled plane has its specular highlight of the sun, and in 4.x its diffuse under
    # the specular layer (tests/test_core_bsdf.py): here its Diffuse Color is the texel times
    # one factor over the whole plane, the texture mapped as on the Diffuse planes.
    lambert = mask & ~principled
    err = np.abs(image[lambert] - albedo[lambert] * SUN / math.pi)
    col_err = np.abs(passes["DiffCol"][lambert] - albedo[lambert])
    attr_err = np.abs(passes["DiffCol"][attribute] - albedo[attribute])
    lit = principled & (albedo.sum(axis=-1) > 0.1)
    layer = passes["DiffCol"][lit].sum(axis=-1) / albedo[lit].sum(axis=-1)
    bh.record("texture-planes-analytic", blender=blender, pixels=int(mask.sum()),
              max_abs_err=float(err.max()), diffcol_max_err=float(col_err.max()),
              attribute_pixels=int(attribute.sum()), attribute_max_err=float(attr_err.max()),
              attribute_mean_err=float(attr_err.mean()), principled_pixels=int(lit.sum()),
              principled_layer=float(layer.mean()), principled_layer_spread=float(np.ptp(layer)))
    # Point colours, linear across each triangle, read at the pixel centre where the renders
    # average 8 jittered samples (their mean off the centre by about a tenth of a pixel, over
    # which the colour changes by 0.004): measured max 0.0050, mean 0.0015. Corners swapped or
    # the wrong diagonal would be off by 0.1 to 0.8.
    assert attribute.sum() > 250 and attr_err.max() < 0.01 and attr_err.mean() < 0.003
    assert mask.sum() > 800  # measured 1275 pixels lie wholly within one texel or face
    # Every texel value appears (a flip or a wrong colour space would move them): float
    # rounding only, measured 2.6e-7 (4.5 and 3.4).
    assert err.max() < 1e-4 and col_err.max() < 1e-4
    # The layering's factor depends on the view direction only, the same over the plane seen
    # by the orthographic camera: float rounding (a wrong texel would move it by 0.1 or more).
    assert lit.sum() > 100 and np.ptp(layer) < 1e-4 and 0.9 < layer.mean() <= 1.0 + 1e-6
    # The CLIP plane is black around its middle half, EXTEND is not.
    assert (albedo[mask] == 0.0).all(axis=-1).sum() > 50


@pytest.mark.blender
def test_odd_textures_render_with_warnings(blender):
    """A missing image file, a texture node without an image, an HDR image above 1, no UV map:
    the render goes on, says what it did, and shows magenta where Cycles does."""
    out_dir = tempfile.mkdtemp(prefix="odd_textures_")
    try:
        out = os.path.join(out_dir, "odd.exr")
        run = fh.run(blender, ["--scene", "odd_textures", "--engine", "RSM", "--res", "104",
                               "--passes", "use_pass_diffuse_color"], out)
        passes, meta = fh._load(out)
    finally:
        shutil.rmtree(out_dir, ignore_errors=True)
    for message in ("image 'Missing' has no pixels", "has no image; rendered magenta",
                    "Object 'Bright' has a texture but no UV map"):
        assert message in run.output, message
    xy = fh.pixel_world_xy(meta, TEX_RES)
    colour = passes["DiffCol"]
    for i, expected in enumerate([(1, 0, 1), (1, 0, 1), (1.0, 0.5, 0.1)]):
        # The middle of each plane; the bright image is clamped to an albedo of 1, read at UV 0.
        centre = (np.abs(xy[..., 0] - (2.0 * i + 0.95)) < 0.5) & (np.abs(xy[..., 1] - 0.95) < 0.5)
        np.testing.assert_allclose(colour[centre], np.broadcast_to(expected, colour[centre].shape),
                                   atol=1e-6)


@pytest.mark.blender
def test_textured_room_against_cycles(blender):
    """A textured wall (Linear, REPEAT) lighting a room with one bounce: mean and error."""
    cycles, _ = fh.render(blender, "textured_room", "CYCLES", 64, samples=128, bounces=1)
    rsm, _ = fh.render(blender, "textured_room", "RSM", 64)
    figures, failures = render_report.compare_with_cycles(
        "textured_room_vs_cycles", bh.BLENDER_IDS[blender], rsm["Combined"], cycles["Combined"],
        checks=("rel_rmse", "mean_ratio", "fail_share"))
    bh.record("texture-room-vs-cycles", blender=blender, **figures)
    # Blending the 8-bit sRGB texels after decoding them instead of before, unlike Cycles, made
    # the image several times these margins too bright.
    assert not failures, "\n".join(failures)
