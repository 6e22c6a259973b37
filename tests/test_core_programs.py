"""Material programs in the core (csrc/rsm_program.c), without Blender: programs written word
by word here against the formulas of Cycles' nodes (evaluated in numpy on the plain texture's
albedo), the validation of bad programs (a ValueError naming the material and the word), the
unchanged fast path of a scene without programs, and the same pixels for any thread count.
"""

import colorsys
import math

import numpy as np
import pytest

from rsm_render import core
from test_textures import _plane_scene

OPS = {name: (i, sig, enums) for i, (name, sig, enums) in enumerate(core.PROGRAM_OPS)}
RES = 32
SETTINGS = dict(width=RES, height=RES, aa_samples=1, indirect=0)
TEXTURE = np.random.default_rng(5).uniform(0.02, 0.98, (4, 5, 3)).astype(np.float32)


def bits(x):
    return int(np.array([x], np.float32).view(np.int32)[0])


class Asm:
    """A program written by hand: registers allocated in order, constants loaded first."""

    def __init__(self):
        self.n, self.consts, self.code = 0, [], []

    def reg(self, width=1):
        self.n += width
        return self.n - width

    def const(self, *values):
        r = self.reg(len(values))
        self.consts += [(r + i, v) for i, v in enumerate(values)]
        return r

    def op(self, name, *operands):
        """operands as the signature spells them; a None for a written register allocates it."""
        index, sig, enums = OPS[name]
        words, outs = [index], []
        for letter, x in zip(sig, operands, strict=True):
            if letter in "FV" and x is None:
                x = self.reg(3 if letter == "V" else 1)
                outs.append(x)
            if letter == "k":
                x = bits(x)
            if letter == "T":
                words += list(np.asarray(x, np.float32).reshape(-1).view(np.int32))
                continue
            if letter == "e" and isinstance(x, str):
                x = enums.index(x)
            words.append(int(x))
        self.code += words
        return outs[0] if len(outs) == 1 else tuple(outs)

    def words(self, color=-1, alpha=-1, normal=-1):
        head = [self.n, len(self.consts), len(self.code), color, alpha, normal]
        for r, v in self.consts:
            head += [r, bits(v)]
        return head + self.code


def plane(program=None):
    """test_textures.py's 2 m plane (UVs -0.5 to 1.5) with TEXTURE, and a program."""
    sc = _plane_scene(TEXTURE, core.TEX_REPEAT, core.TEX_LINEAR)
    if program is not None:
        st = np.array([(0, 0), (0, 1), (1, 0), (1, 1)], dtype=np.float64)
        sc["mat_texture"] = [-1]
        sc["mat_program"] = [0]
        sc["program"] = program
        sc["prog_uvs"] = np.asarray(sc["uvs"])[None]
        # Generated: the plane's own [0, 1] box (z 0.5); Object: its positions.
        sc["prog_generated"] = np.column_stack([st, np.full(4, 0.5)])
        sc["prog_object"] = sc["positions"]
    return sc


def albedo(sc, **settings):
    out = core.render(sc, dict(SETTINGS, **settings), outputs=["albedo"])
    return out["albedo"].astype(np.float64)


def textured_program(asm, vector=None):
    """UV -> (vector) -> IMAGE: the texture's colour register."""
    uv = asm.op("UV", None, 0)
    color, _ = asm.op("IMAGE", None, None, 0, uv if vector is None else vector(uv))
    return color


@pytest.fixture(scope="module")
def plain():
    """The plain texture's albedo (the fast path, mat_texture)."""
    return albedo(plane())


def test_texture_program_matches_the_fast_path(plain):
    a = Asm()
    c = textured_program(a)
    np.testing.assert_array_equal(albedo(plane(a.words(color=c))), plain)


def test_scene_without_programs_is_unchanged(plain):
    """mat_program of -1 everywhere (and empty program arrays) change no pixel."""
    sc = plane()
    sc["mat_program"] = [-1]
    sc["program"] = np.zeros(0, np.int32)
    np.testing.assert_array_equal(albedo(sc), plain)


def test_mapping_scales_the_uvs(plain):
    """Mapping (Point, scale 2 about the origin) = the plain texture with UVs doubled."""
    a = Asm()
    loc, rot, scale = a.const(0, 0, 0), a.const(0, 0, 0), a.const(2, 2, 1)
    c = textured_program(a, lambda uv: a.op("MAPPING", None, "POINT", uv, loc, rot, scale))
    sc = plane()
    sc["uvs"] = np.asarray(sc["uvs"]) * 2.0
    np.testing.assert_allclose(albedo(plane(a.words(color=c))), albedo(sc), atol=1e-6)


def test_mapping_rotation_and_texture_type_invert_each_other(plain):
    """Point then Texture mapping of the same location, rotation and scale is the identity."""
    a = Asm()
    loc, rot, scale = a.const(0.3, -0.2, 0.1), a.const(0.4, 0.2, 1.1), a.const(1.5, 0.7, 2.0)

    def there_and_back(uv):
        p = a.op("MAPPING", None, "POINT", uv, loc, rot, scale)
        return a.op("MAPPING", None, "TEXTURE", p, loc, rot, scale)
    c = textured_program(a, there_and_back)
    np.testing.assert_allclose(albedo(plane(a.words(color=c))), plain, atol=2e-5)


def rgb_to_hsv(c):
    return np.apply_along_axis(lambda p: colorsys.rgb_to_hsv(*p), -1, c)


def hsv_to_rgb(c):
    return np.apply_along_axis(lambda p: colorsys.hsv_to_rgb(*p), -1, c)


def lerp(a, b, t):
    return a * (1 - t) + b * t


B = np.array([0.7, 0.3, 0.55])


def blend(mode, t, a, b):
    """Cycles' colour blends (kernel/svm/color_util.h), written out in numpy."""
    one = np.ones(3)
    b = np.broadcast_to(b, a.shape)
    if mode == "MIX": return lerp(a, b, t)
    if mode == "DARKEN": return lerp(a, np.minimum(a, b), t)
    if mode == "MULTIPLY": return lerp(a, a * b, t)
    if mode == "LIGHTEN": return lerp(a, np.maximum(a, b), t)
    if mode == "ADD": return lerp(a, a + b, t)
    if mode == "SUBTRACT": return lerp(a, a - b, t)
    if mode == "DIFFERENCE": return lerp(a, np.abs(a - b), t)
    if mode == "EXCLUSION": return np.maximum(lerp(a, a + b - 2 * a * b, t), 0)
    if mode == "SCREEN": return one - ((1 - t) + t * (one - b)) * (one - a)
    if mode == "OVERLAY":
        return np.where(a < 0.5, a * ((1 - t) + 2 * t * b),
                        1 - ((1 - t) + 2 * t * (1 - b)) * (1 - a))
    if mode == "DIVIDE": return np.where(b != 0, (1 - t) * a + t * a / np.where(b != 0, b, 1), a)
    if mode == "DODGE":
        tmp = 1 - t * b
        q = np.minimum(a / np.where(tmp > 0, tmp, 1), 1)
        return np.where(a == 0, a, np.where(tmp <= 0, 1, q))
    if mode == "BURN":
        tmp = (1 - t) + t * b
        return np.where(tmp <= 0, 0, np.clip(1 - (1 - a) / np.where(tmp > 0, tmp, 1), 0, 1))
    if mode == "SOFT_LIGHT":
        scr = one - (one - b) * (one - a)
        return (1 - t) * a + t * ((one - a) * b * a + a * scr)
    if mode == "LINEAR_LIGHT": return a + t * (2 * b - 1)
    ha, hb = rgb_to_hsv(a), rgb_to_hsv(b)
    if mode == "HUE":
        h = ha.copy(); h[..., 0] = hb[..., 0]
        return np.where(hb[..., 1:2] != 0, lerp(a, hsv_to_rgb(h), t), a)
    if mode == "SATURATION":
        h = ha.copy(); h[..., 1] = (1 - t) * ha[..., 1] + t * hb[..., 1]
        return np.where(ha[..., 1:2] != 0, hsv_to_rgb(h), a)
    if mode == "COLOR":
        h = ha.copy(); h[..., :2] = hb[..., :2]
        return np.where(hb[..., 1:2] != 0, lerp(a, hsv_to_rgb(h), t), a)
    assert mode == "VALUE"
    h = ha.copy(); h[..., 2] = (1 - t) * ha[..., 2] + t * hb[..., 2]
    return hsv_to_rgb(h)


@pytest.mark.parametrize("mode", OPS["MIX_COLOR"][2])
def test_mix_blend_modes(plain, mode):
    """Every blend mode of the texture with a constant at factor 0.6 (clamped output)."""
    a = Asm()
    fac, other = a.const(0.6), a.const(*B)
    c = textured_program(a)
    out = a.op("MIX_COLOR", None, mode, 1, 1, fac, c, other)
    expected = np.clip(blend(mode, 0.6, plain, B), 0, 1)
    np.testing.assert_allclose(albedo(plane(a.words(color=out))), expected, atol=2e-5)


def test_mix_factor_clamp_and_unclamped_result(plain):
    """A factor of 1.5 is clamped to 1 with clamp factor, kept without; the result, unclamped,
    is still clamped where it becomes the albedo."""
    for clamp in (0, 1):
        a = Asm()
        fac, other = a.const(1.5), a.const(*B)
        c = textured_program(a)
        out = a.op("MIX_COLOR", None, "MIX", clamp, 0, fac, c, other)
        expected = np.clip(lerp(plain, B, 1.0 if clamp else 1.5), 0, 1)
        np.testing.assert_allclose(albedo(plane(a.words(color=out))), expected, atol=2e-5)


def test_hue_saturation_value(plain):
    a = Asm()
    hue, sat, val, fac = a.const(0.3), a.const(1.4), a.const(0.8), a.const(0.9)
    out = a.op("HSV", None, hue, sat, val, fac, textured_program(a))
    hsv = rgb_to_hsv(plain)
    hsv[..., 0] = np.mod(hsv[..., 0] + 0.3 + 0.5, 1.0)
    hsv[..., 1] = np.clip(hsv[..., 1] * 1.4, 0, 1)
    hsv[..., 2] *= 0.8
    expected = np.clip(lerp(plain, hsv_to_rgb(hsv), 0.9), 0, 1)
    np.testing.assert_allclose(albedo(plane(a.words(color=out))), expected, atol=2e-5)


def test_invert_gamma_bright_contrast(plain):
    a = Asm()
    fac, gamma, bright, contrast = a.const(0.7), a.const(1.8), a.const(0.1), a.const(0.4)
    inv = a.op("INVERT", None, fac, textured_program(a))
    g = a.op("GAMMA", None, inv, gamma)
    out = a.op("BRIGHT_CONTRAST", None, g, bright, contrast)
    x = lerp(plain, 1 - plain, 0.7) ** 1.8
    expected = np.clip(np.maximum((1 + 0.4) * x + 0.1 - 0.4 * 0.5, 0), 0, 1)
    np.testing.assert_allclose(albedo(plane(a.words(color=out))), expected, atol=2e-5)


@pytest.mark.parametrize("interpolate", [0, 1])
def test_ramp_table_on_the_luminance(plain, interpolate):
    """ColorRamp: the table (here a ramp from blue to orange, alpha unused) looked up at the
    texture's luminance, between entries or at the entry below."""
    table = np.zeros((core.PROGRAM_TABLE, 4))
    x = np.linspace(0, 1, core.PROGRAM_TABLE)
    table[:, 0], table[:, 1], table[:, 2] = x ** 2, 0.5 * x, 1 - x
    a = Asm()
    luma = a.op("LUMA", None, textured_program(a))
    out, _ = a.op("RAMP", None, None, luma, interpolate, table)
    f = (plain @ np.array([0.2126, 0.7152, 0.0722])) * (core.PROGRAM_TABLE - 1)
    i = np.floor(f).astype(int)
    t = (f - i)[..., None] if interpolate else 0.0
    expected = lerp(table[i, :3], table[np.minimum(i + 1, core.PROGRAM_TABLE - 1), :3], t)
    np.testing.assert_allclose(albedo(plane(a.words(color=out))), expected, atol=3e-5)


MATH = {
    "ADD": lambda a, b, c: a + b, "MULTIPLY": lambda a, b, c: a * b,
    "DIVIDE": lambda a, b, c: a / b, "POWER": lambda a, b, c: a ** b,
    "MULTIPLY_ADD": lambda a, b, c: a * b + c, "SQRT": lambda a, b, c: np.sqrt(a),
    "LOGARITHM": lambda a, b, c: np.log(a) / np.log(b),
    "SMOOTH_MIN": lambda a, b, c: (np.minimum(a, b)
                                   - np.maximum(c - np.abs(a - b), 0) ** 3 / c ** 2 / 6),
    "WRAP": lambda a, b, c: a - (b - c) * np.floor((a - c) / (b - c)),
    "PINGPONG": lambda a, b, c: np.abs(np.mod((a - b) / (2 * b), 1) * 2 * b - b),
    "SINE": lambda a, b, c: np.sin(a), "ARCTAN2": lambda a, b, c: np.arctan2(a, b),
    "FLOORED_MODULO": lambda a, b, c: a - np.floor(a / b) * b,
    "SNAP": lambda a, b, c: np.floor(a / b) * b,
    "COMPARE": lambda a, b, c: (np.abs(a - b) <= c) * 1.0,
}


@pytest.mark.parametrize("name", sorted(MATH))
def test_math_on_each_channel(plain, name):
    """Math of each channel (through a separate, three MATH, a combine) with b 0.35, c 0.2."""
    a = Asm()
    b, c = a.const(0.35), a.const(0.2)
    col = textured_program(a)
    chans = [a.op("MATH", None, name, 0, col + k, b, c) for k in range(3)]
    out = a.op("COMBINE", None, *chans)
    expected = np.clip(MATH[name](plain, 0.35, 0.2), 0, 1)
    np.testing.assert_allclose(albedo(plane(a.words(color=out))), expected, atol=3e-5)


def test_checker_and_gradient_on_generated(plain):
    """Checker of scale 2 on Generated coordinates (two cells a side over the plane), mixed by
    a linear gradient (Generated x)."""
    a = Asm()
    gen = a.op("GENERATED", None)
    c1, c2, scale = a.const(0.9, 0.8, 0.1), a.const(0.1, 0.2, 0.6), a.const(2.0)
    chk, _ = a.op("CHECKER", None, None, gen, c1, c2, scale)
    grad = a.op("GRADIENT", None, "LINEAR", gen)
    out = a.op("MIX_COLOR", None, "MULTIPLY", 1, 1, grad, chk, textured_program(a))
    px = (np.arange(RES) + 0.5) / RES
    gx, gy = np.meshgrid(px, px)
    # Cycles' checker: colour 1 where (xi % 2 == yi % 2) == (zi % 2), on (p x scale + 1e-6) x
    # 0.999999; z = 0.5 x 2 comes out just under 1, so zi = 0.
    cell = ((np.floor(gx * 2) + np.floor(gy * 2)) % 2 == 1)
    chk_np = np.where(cell[..., None], [0.9, 0.8, 0.1], [0.1, 0.2, 0.6])
    expected = np.clip(lerp(chk_np, chk_np * plain, gx[..., None]), 0, 1)
    np.testing.assert_allclose(albedo(plane(a.words(color=out))), expected, atol=3e-5)


def test_image_alpha_reads_the_alpha_plane(plain):
    """The Image Texture's Alpha is the texture's alpha plane (tex_alpha), sampled as its colour
    is: a program whose colour is the Alpha gives the very albedo of one whose colour is a
    texture holding those values as RGB; a texture without a plane reads opaque (1)."""
    alpha = np.random.default_rng(6).uniform(0.0, 1.0, TEXTURE.shape[:2]).astype(np.float32)

    def colour_of(texture, output):
        asm = Asm()
        color, a = asm.op("IMAGE", None, None, texture, asm.op("UV", None, 0))
        return asm.words(color=asm.op("SPLAT", None, a) if output == "alpha" else color)

    def scene(words, with_plane=True):
        """plane() with the program, texture 1 holding the alpha as RGB, and texture 0's alpha
        plane (with_plane)."""
        sc = plane(words)
        h, w = TEXTURE.shape[:2]
        sc["textures"] = np.stack([sc["textures"][0], core.texture_row(h * w, w, h)])
        sc["tex_pixels"] = np.concatenate([TEXTURE.reshape(-1, 3),
                                           np.repeat(alpha.reshape(-1, 1), 3, axis=1)])
        if with_plane:
            sc["tex_alpha_offset"] = np.array([0, -1], np.int32)
            sc["tex_alpha"] = alpha.reshape(-1)
        return sc
    from_alpha = albedo(scene(colour_of(0, "alpha")))
    from_rgb = albedo(scene(colour_of(1, "color")))
    assert np.array_equal(from_alpha, from_rgb)
    assert from_alpha.std() > 0.1
    opaque = albedo(scene(colour_of(0, "alpha"), with_plane=False))
    assert np.array_equal(opaque, np.ones_like(from_alpha))


def test_program_without_a_colour_leaves_the_albedo(plain):
    """A program that computes only an alpha (or a normal colour) leaves the material's albedo
    as it is: the plain texture's, the fast path's pixels."""
    asm = Asm()
    _, a = asm.op("IMAGE", None, None, 0, asm.op("UV", None, 0))
    sc = plane(asm.words(alpha=a))
    sc["mat_texture"] = [0]
    assert np.array_equal(albedo(sc), plain)


def test_same_pixels_for_any_thread_count():
    a = Asm()
    hue, sat, val, fac = a.const(0.2), a.const(1.2), a.const(1.0), a.const(1.0)
    out = a.op("HSV", None, hue, sat, val, fac, textured_program(a))
    sc = plane(a.words(color=out))
    settings = dict(SETTINGS, width=64, height=64, aa_samples=4, indirect=1)
    one = core.render(sc, dict(settings, threads=1), outputs=["combined"])["combined"]
    four = core.render(sc, dict(settings, threads=4), outputs=["combined"])["combined"]
    np.testing.assert_array_equal(one, four)
    assert np.isfinite(one).all() and one[..., :3].max() > 0


def _good():
    a = Asm()
    fac = a.const(0.5)
    out = a.op("INVERT", None, fac, textured_program(a))
    return a.words(color=out)


def _set(words, index, value):
    w = list(words)
    w[index] = value
    return w


HEAD = core.PROGRAM_HEADER + 2  # the code's first word (one constant)


@pytest.mark.parametrize("name, words, match", [
    ("bad opcode", lambda w: _set(w, HEAD, 999), "word 0 of its code is opcode 999"),
    ("register out of range", lambda w: _set(w, HEAD + 1, 4000), "register 4000"),
    ("texture out of range", lambda w: _set(w, HEAD + 3 + 3, 7), "texture 7"),
    ("uv map out of range", lambda w: _set(w, HEAD + 2, 3), "UV map 3"),
    ("too many registers", lambda w: _set(w, 0, 100000), "word 0 \\(registers\\)"),
    ("code past the end", lambda w: _set(w, 2, 10 ** 6), "past the"),
    ("output register", lambda w: _set(w, 3, 999), "colour output"),
    ("nan constant", lambda w: _set(w, core.PROGRAM_HEADER + 1, bits(float("nan"))), "constant 0"),
    ("unset read", lambda w: _set(_set(w, 0, w[0] + 3), HEAD + 10, w[0]),
     r"word 10 \(INVERT operand\) reads register 11 before any constant or instruction sets it"),
    ("unset output", lambda w: _set(_set(w, 0, w[0] + 3), 3, w[0]), "which nothing sets"),
    ("truncated", lambda w: w[:-2] and _set(w[:-2], 2, len(w) - 2 - HEAD), "runs past the end"),
])
def test_bad_programs_are_refused(name, words, match):
    sc = plane(words(_good()))
    with pytest.raises(ValueError, match="material 0's program.*" + match):
        core.render(sc, SETTINGS)


def test_bad_offsets_and_inputs_are_refused():
    sc = plane(_good())
    sc["mat_program"] = [5000]
    with pytest.raises(ValueError, match=r"mat_program\[0\] = 5000"):
        core.render(sc, SETTINGS)
    sc = plane(_good())
    sc["prog_uvs"] = np.zeros((3, 2), np.float32)
    with pytest.raises(ValueError, match="prog_uvs has 3 rows"):
        core.render(sc, SETTINGS)
    a = Asm()
    out = a.op("GENERATED", None)
    sc = plane(a.words(color=out))
    del sc["prog_generated"]
    with pytest.raises(ValueError, match="GENERATED at word 0 reads a per-vertex input"):
        core.render(sc, SETTINGS)


def test_program_fold_checks_its_code():
    regs = np.zeros(4, np.float32)
    with pytest.raises(ValueError, match="opcode"):
        core.program_fold([77], regs)
    with pytest.raises(ValueError, match="texture 0"):
        core.program_fold([OPS["IMAGE"][0], 0, 3, 0, 0], regs)
    core.program_fold([OPS["MATH"][0], 3, OPS["MATH"][2].index("ARCTAN2"), 0, 0, 1, 2], regs)
    assert regs[3] == 0.0 and math.isfinite(regs[3])
