"""The albedo stage (csrc/rsm_albedo_cache.h): each camera sample's albedo evaluated once per
render and summed per fragment, the sums read by every irradiance pass and by the shade stage
where a fragment's samples are lit alike. Against the same render evaluating it per pass
(albedo_cache=0), for textured, vertex-coloured, program, normal-mapped and alpha materials:
the same indirect and albedo planes bit for bit (the sums are the floats each pass computed),
the direct light within the rounding of a product's order; the very same pixels for a plain
scene (which keeps nothing) and for any thread count; and its memory counted in the estimate."""

import re

import numpy as np
import pytest

from rsm_render import core
import core_scenes as cs
from test_core_programs import Asm, textured_program

# (sum_k rho_k) E against sum_k (rho_k E) over n <= 16 samples, and the light's own sum: each
# a float sum of at most 17 non-negative terms, within 17 x 2^-24 = 1.0e-6 relative; twice that.
RTOL = 2 * 17 * 2.0**-24
SETTINGS = dict(width=64, height=64, aa_samples=16, samples=64, bounces=2, threads=1)


def _materials_scene(kind, subdivide=4):
    """The Cornell box with its white material (walls, boxes) made `kind`: an sRGB texture, vertex
    colours, a program (UV -> Image Texture), the texture with a tangent-space normal map, or the
    texture on an alpha 0.6 material (the boxes and walls half seen through); red and green
    stay plain."""
    sc = cs.cornell_box("spot", subdivide=subdivide)
    p = np.asarray(sc["positions"], np.float64)
    n_v = len(p)
    rng = np.random.default_rng(7)
    texture = (rng.integers(0, 256, (8, 8, 3)) / 255.0).astype(np.float32)
    sc["uvs"] = np.column_stack([p[:, 0] + 0.3 * p[:, 1], p[:, 2] + 0.7 * p[:, 1]]).astype(np.float32)
    sc["textures"] = core.texture_row(0, 8, 8, core.TEX_REPEAT, core.TEX_LINEAR, srgb=True)[None]
    sc["tex_pixels"] = texture.reshape(-1, 3)
    n_m = len(sc["mat_albedo"])
    sc["mat_texture"] = np.full(n_m, -1, np.int32)
    if kind == "vertex":
        sc["colors"] = rng.uniform(0.0, 1.0, (n_v, 3)).astype(np.float32)
        sc["mat_flags"] = np.array([core.MAT_VERTEX_COLOR] + [0] * (n_m - 1), np.int32)
    elif kind == "program":
        a = Asm()
        c = textured_program(a)
        sc["mat_program"] = np.array([0] + [-1] * (n_m - 1), np.int32)
        sc["program"] = a.words(color=c)
        sc["prog_uvs"] = np.asarray(sc["uvs"])[None]
        sc["prog_generated"] = (p + 1.0) / 2.0
        sc["prog_object"] = p
    else:
        sc["mat_texture"][0] = 0
    if kind == "normal":
        bumps = rng.uniform(0.3, 0.7, (8, 8, 3)).astype(np.float32)
        bumps[..., 2] = 1.0
        sc["textures"] = np.stack([sc["textures"][0], core.texture_row(64, 8, 8)])
        sc["tex_pixels"] = np.concatenate([sc["tex_pixels"], bumps.reshape(-1, 3)])
        sc["tangents"] = np.tile(np.array([1, 0, 0, 1], np.float32), (n_v, 1))
        sc["mat_detail"] = np.stack([core.detail_row(core.NORMAL_TANGENT, normal_texture=1)] +
                                    [core.detail_row()] * (n_m - 1))
    if kind == "alpha":
        sc["mat_detail"] = np.stack([core.detail_row(alpha=0.6)] + [core.detail_row()] * (n_m - 1))
    return sc


@pytest.mark.parametrize("kind", ["texture", "vertex", "program", "normal", "alpha"])
def test_cached_albedo_gives_the_evaluated_image(kind):
    sc = _materials_scene(kind)
    planes = ["combined", "direct", "indirect", "albedo"]
    off = core.render(sc, dict(SETTINGS, albedo_cache=0), outputs=planes)
    on = core.render(sc, dict(SETTINGS, albedo_cache=1), outputs=planes)
    for name in ("indirect", "albedo"):
        assert np.array_equal(on[name], off[name]), name
    assert off["indirect"].max() > 0.01 * off["direct"].max()  # the passes read the sums
    for name in ("combined", "direct"):
        assert np.isfinite(on[name]).all()
        np.testing.assert_allclose(on[name], off[name], rtol=RTOL, atol=1e-12, err_msg=name)


@pytest.mark.parametrize("kind", ["plain", "texture", "program"])
def test_cache_same_pixels_for_any_thread_count(kind):
    sc = cs.cornell_box("spot", subdivide=4) if kind == "plain" else _materials_scene(kind)
    one = core.render(sc, dict(SETTINGS, threads=1))
    three = core.render(sc, dict(SETTINGS, threads=3))
    for name in ("combined", "direct", "indirect", "albedo"):
        assert np.array_equal(one[name], three[name]), name


def test_plain_scene_is_unchanged():
    """No material's albedo varies: no cache, the very same pixels with it on or off."""
    sc = cs.cornell_box("spot", subdivide=4)
    on = core.render(sc, dict(SETTINGS, albedo_cache=1))
    off = core.render(sc, dict(SETTINGS, albedo_cache=0))
    for name in ("combined", "direct", "indirect", "albedo"):
        assert np.array_equal(on[name], off[name]), name


def test_dense_view_keeps_no_sums():
    """Walls of 200 x 200 quads each at 32 x 32 pixels: most pixels split among more triangles
    than the room counted (4 fragments a pixel on average), so the stage keeps nothing and the
    passes evaluate the albedo as before: the very same pixels as without it (with the sums,
    the direct light would differ in its last bits)."""
    sc = _materials_scene("texture", subdivide=200)
    settings = dict(SETTINGS, width=32, height=32, indirect=0)
    on = core.render(sc, dict(settings, albedo_cache=1))
    off = core.render(sc, dict(settings, albedo_cache=0))
    assert np.array_equal(on["combined"], off["combined"])
    coarse = _materials_scene("texture")
    on = core.render(coarse, dict(settings, albedo_cache=1))
    off = core.render(coarse, dict(settings, albedo_cache=0))
    assert not np.array_equal(on["combined"], off["combined"])


def _estimate(sc, **settings):
    """The render's estimate of its bytes, from the core's refusal at a 1-byte limit (GiB, 2
    digits; the core's own check, which knows the scene, past core.render's size check)."""
    s = dict(core.DEFAULT_SETTINGS, width=1920, height=1080, aa_samples=16, memory_limit=1.0,
             **settings)
    planes = {"combined": np.zeros((1080, 1920, 4), np.float32)}
    with pytest.raises(MemoryError) as e:
        core._core.render(core.pack_scene(sc), s, planes, None)
    return float(re.search(r"needs about ([\d.]+) GiB", str(e.value)).group(1))


def test_estimate_counts_the_cache_at_full_hd():
    """At 1920 x 1080 x 16 samples the sums take at most 56 bytes a pixel (room for 4 fragments
    of 12 bytes and an 8-byte index: 0.108 GiB), counted where some material's albedo varies and
    the stage is on, and only there."""
    plain = cs.cornell_box("spot")
    textured = _materials_scene("texture")
    cache = (1920 * 1080 * 56 + 1081 * 8) / 2**30
    base = _estimate(textured, albedo_cache=0)
    assert _estimate(textured) == pytest.approx(base + cache, abs=0.011)
    assert _estimate(plain) == pytest.approx(_estimate(plain, albedo_cache=0), abs=1e-9)
