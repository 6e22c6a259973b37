"""The camera samples' albedo cache (csrc/rsm_albedo_cache.h): each sample's albedo evaluated
once per render, packed in 32 bits (the square root per channel, 11/11/10 bits), and read by the
shade stage and every irradiance pass. Against the same render evaluating it per pass
(albedo_cache=0): within the packing's error for textured, vertex-coloured, program, normal-mapped
and alpha materials; exactly the same pixels for a plain scene (which allocates nothing) and for
any thread count; and its memory counted in the estimate, 4 bytes a sample."""

import re

import numpy as np
import pytest

from rsm_render import core
import core_scenes as cs
from test_core_programs import Asm, textured_program

# The packing's bound per channel on an albedo in [0, 1] (rsm_albedo_cache.h): sqrt(x) / Q +
# 1 / (4 Q^2) at x = 1.
EPS = np.array([1 / 2047 + 0.25 / 2047**2, 1 / 2047 + 0.25 / 2047**2, 1 / 1023 + 0.25 / 1023**2])
SETTINGS = dict(width=64, height=64, aa_samples=16, samples=64, bounces=2, threads=1)


def _srgb(x):
    x = np.clip(x, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)


def _materials_scene(kind):
    """The Cornell box with its white material (walls, boxes) made `kind`: an sRGB texture, vertex
    colours, a program (UV -> Image Texture), the texture with a tangent-space normal map, or the
    texture on an alpha 0.6 material (the boxes and walls half seen through); red and green
    stay plain."""
    sc = cs.cornell_box("spot", subdivide=4)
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
def test_cached_albedo_is_the_evaluated_one_within_its_packing(kind):
    """The receivers' light is the same with and without the cache (the bounce's texels read
    the albedo themselves), so a pixel moves by sum_k (rho'_k - rho_k) L_k / n: at most EPS
    times its mean L, which combined / albedo estimates (the samples' albedos may differ inside
    a pixel: a factor 1.5 of room); a mean bias under 1e-4 of the mean, and under a fifth of an
    8-bit step on the display (the packing's 7e-4 of full scale); the albedo pass within EPS."""
    sc = _materials_scene(kind)
    planes = ["combined", "albedo"]
    off = core.render(sc, dict(SETTINGS, albedo_cache=0), outputs=planes)
    on = core.render(sc, dict(SETTINGS, albedo_cache=1), outputs=planes)
    a, b = off["combined"][..., :3].astype(np.float64), on["combined"][..., :3].astype(np.float64)
    assert np.isfinite(b).all()
    assert not np.array_equal(a, b)  # the cache is read: its values are not exact
    rho = off["albedo"].astype(np.float64)
    seen = (rho >= 0.05).all(axis=-1)
    assert seen.mean() > 0.5
    bound = 1.5 * EPS * a[seen] / rho[seen] + 1e-7
    worst = (np.abs(b - a)[seen] / bound).max()
    assert worst <= 1.0, f"{kind}: {worst:.2f} x the packing's bound"
    assert abs((b - a).mean()) <= 1e-4 * a.mean()
    assert np.abs(_srgb(b) - _srgb(a)).max() <= 7e-4 * 1.05
    # The albedo pass: the mean of the samples' packed albedos.
    assert (np.abs(on["albedo"] - rho) <= EPS + 1e-7).all()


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
    """At 1920 x 1080 x 16 samples the cache is 4 bytes a sample, 0.124 GiB, counted where some
    material's albedo varies and the cache is on, and only there."""
    plain = cs.cornell_box("spot")
    textured = _materials_scene("texture")
    cache = 1920 * 1080 * 16 * 4 / 2**30
    base = _estimate(textured, albedo_cache=0)
    assert _estimate(textured) == pytest.approx(base + cache, abs=0.011)
    assert _estimate(plain) == pytest.approx(_estimate(plain, albedo_cache=0), abs=1e-9)
