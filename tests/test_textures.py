"""Image textures and colour attributes: the core's sampling (analytic, no Blender), then the
export from both Blenders (a textured plane's pixels are albedo(texel) / pi x E exactly), and a
textured room against Cycles.
"""

import math

import numpy as np
import pytest

import blender_harness as bh
import core_scenes as cs
import feature_harness as fh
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
    ("textures", [[0, 4, 2, 0, 0]], "reaches past"),
    ("textures", [[0, 3, 2, 5, 0]], "extension = 5"),
    ("textures", [[0, 3, 2, 0, 2]], "interpolation = 2"),
    ("textures", [[0, 0, 2, 0, 0]], "0 x 2"),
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
