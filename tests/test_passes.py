"""Render passes: every pass turned on in the view layer is in Blender's multilayer EXR, holds
what Cycles holds there, and the passes recombine into Combined as Cycles' do.

Cycles' convention (measured here, both Blenders, on passes_room): the light passes have the
surface colour divided out, Combined = DiffCol * (DiffDir + DiffInd) + GlossCol * GlossDir + Emit
to 5e-7 (the room is diffuse: its glossy passes are black in both engines). Its Z is
the distance along the camera axis (pixels at the image corners, 33 degrees off the axis,
agree with ours to 1.000, where the distance along the ray would be 1.2 times larger) of one
sample per pixel, 1e10 where nothing is hit; its Normal the world-space shading normal
averaged over the pixel's samples (0 on the background).
"""

import os
import shutil
import subprocess
import tempfile

import numpy as np
import pytest

import blender_harness as bh
import feature_harness as fh
import figure_table
import render_report

pytestmark = pytest.mark.blender

RES = 64
ALL_PASSES = ("use_pass_diffuse_direct", "use_pass_diffuse_indirect", "use_pass_diffuse_color",
              "use_pass_glossy_direct", "use_pass_glossy_color",
              "use_pass_emit", "use_pass_normal", "use_pass_z", "use_pass_shadow")
CHANNELS = {"Combined": 4, "DiffDir": 3, "DiffInd": 3, "DiffCol": 3, "GlossDir": 3, "GlossCol": 3,
            "Emit": 3, "Normal": 3, "Depth": 1, "Shadow": 3}
_cache = {}


def _render(blender, engine):
    key = (blender, engine)
    if key not in _cache:
        # Cycles: 64 samples and one bounce take about 3 s at 64 x 64.
        _cache[key] = fh.render(blender, "passes_room", engine, RES, ALL_PASSES,
                                samples=64, bounces=1)
    return _cache[key]


def _interior(hit, normal=None):
    """Pixels that hit geometry and whose 8 neighbours do too (no silhouette edge), and when
    a normal pass is given, whose 8 neighbours have the same normal (no edge between faces)."""
    inner = hit.copy()
    inner[[0, -1], :] = False
    inner[:, [0, -1]] = False
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            inner[1:-1, 1:-1] &= hit[1 + dy:RES - 1 + dy, 1 + dx:RES - 1 + dx]
            if normal is not None:
                step = normal[1 + dy:RES - 1 + dy, 1 + dx:RES - 1 + dx] - normal[1:-1, 1:-1]
                inner[1:-1, 1:-1] &= np.abs(step).max(axis=-1) < 1e-3
    return inner


def test_every_pass_present_and_recombines(blender):
    passes, _ = _render(blender, "RSM")
    assert {name: p.shape[-1] for name, p in passes.items()} == CHANNELS
    combined = passes["Combined"][..., :3]
    recombined = (passes["DiffCol"] * (passes["DiffDir"] + passes["DiffInd"])
                  + passes["GlossCol"] * passes["GlossDir"] + passes["Emit"])
    err = float(np.abs(recombined - combined).max())
    bh.record("passes-recombine", blender=blender, max_abs_err=err,
              combined_max=float(combined.max()))
    assert err < 1e-5  # float rounding: measured 2.4e-7 (combined up to 2.0)
    # Each pass has something in it: direct and bounce light, the emitter, a shadow.
    assert passes["DiffDir"].max() > 0.5 and passes["DiffInd"].max() > 0.05
    assert passes["Emit"].max() == pytest.approx(2.0, rel=1e-5)
    shadow = passes["Shadow"]
    assert np.array_equal(shadow[..., 0], shadow[..., 2])
    assert 0.0 <= shadow.min() < 0.2 and shadow.max() == 1.0
    background = passes["Depth"][..., 0] >= 1e9
    assert background.any() and (shadow[background] == 1.0).all()


def test_cycles_passes_recombine(blender):
    """The convention the RSM passes follow, checked on Cycles itself."""
    c, _ = _render(blender, "CYCLES")
    recombined = (c["DiffCol"] * (c["DiffDir"] + c["DiffInd"]) + c["GlossCol"] * c["GlossDir"]
                  + c["Emit"])
    err = float(np.abs(recombined - c["Combined"][..., :3]).max())
    bh.record("passes-cycles-recombine", blender=blender, max_abs_err=err)
    assert err < 1e-5  # measured 3.6e-7 (4.5) and 4.8e-7 (3.4)


def test_normal_and_colour_passes_match_cycles(blender):
    r, _ = _render(blender, "RSM")
    c, _ = _render(blender, "CYCLES")
    render_report.add(f"passes_room [{bh.BLENDER_IDS[blender]}]", r["Combined"], c["Combined"],
                      {}, None)
    figures = {name: float(np.abs(r[name] - c[name]).mean())
               for name in ("Normal", "DiffCol", "Emit")}
    hit = (c["Depth"][..., 0] < 1e9) & (r["Depth"][..., 0] < 1e9)
    inner = _interior(hit, c["Normal"])
    normal_inner = float(np.abs(r["Normal"][inner] - c["Normal"][inner]).max())
    bh.record("passes-vs-cycles", blender=blender, normal_inner_max=normal_inner,
              **{f"{k}_mean_abs": v for k, v in figures.items()})
    # Mean |RSM - Cycles| is all at silhouette pixels, whose samples fall differently; away from
    # them the normals are the same flat-face normals (tests/figures.json).
    assert inner.sum() > RES * RES // 4
    bid = bh.BLENDER_IDS[blender]
    failures = [m for m in (figure_table.check("passes_room/vs_cycles", metric, bid, value)
                            for metric, value in (("normal_mean_abs", figures["Normal"]),
                                                  ("diffcol_mean_abs", figures["DiffCol"]),
                                                  ("emit_mean_abs", figures["Emit"]),
                                                  ("normal_inner_max", normal_inner))) if m]
    assert not failures, "\n".join(failures)
    # A flipped or mirrored normal pass would differ by up to 2 here.
    assert np.abs(r["Normal"]).max() == pytest.approx(1.0, abs=1e-5)


def test_depth_matches_cycles(blender):
    r, _ = _render(blender, "RSM")
    c, _ = _render(blender, "CYCLES")
    zr, zc = r["Depth"][..., 0], c["Depth"][..., 0]
    assert (zr[zr >= 1e9] == 1e10).all() and (zc[zc >= 1e9] == 1e10).all()
    hit = (zc < 1e9) & (zr < 1e9)
    inner = _interior(hit)
    ratio = zr[inner] / zc[inner]
    off = np.abs(ratio - 1.0)
    median, p90 = float(np.median(off)), float(np.percentile(off, 90))
    bg_disagree = float(np.mean((zc >= 1e9) != (zr >= 1e9)))
    bh.record("passes-depth-vs-cycles", blender=blender, median_rel=median, p90_rel=p90,
              background_disagree=bg_disagree)
    # Both are one jittered sample per pixel at different points of it, so they differ by the
    # depth change across a pixel, and at silhouettes one sees background where the other does
    # not. The minimum over the pixel's samples (what the core wrote before) gave a median more
    # than twice today's; the distance along the ray would be up to 20 % off at the corners.
    bid = bh.BLENDER_IDS[blender]
    failures = [m for m in (figure_table.check("passes_room/vs_cycles", metric, bid, value)
                            for metric, value in (("depth_median_rel", median),
                                                  ("depth_p90_rel", p90),
                                                  ("background_disagree", bg_disagree))) if m]
    assert not failures, "\n".join(failures)


def test_material_preview():
    """The Properties editor's material preview renders with RSM and shows the material.

    Previews need Blender's window manager: the Blender 3.4 program under Xvfb (the bpy module
    of 4.5 has no windows, and its preview_ensure() renders nothing headless)."""
    program, xvfb = shutil.which("blender"), shutil.which("xvfb-run")
    assert program and xvfb, "needs Debian's blender and xvfb-run (apt-get install xvfb)"
    script = os.path.join(bh.TESTS, "blender", "render_preview.py")
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "previews.npz")
        proc = subprocess.run([xvfb, "-a", "-s", "-screen 0 1024x768x24", program,
                               "--factory-startup", "--python", script, "--", out],
                              capture_output=True, text=True, timeout=180, cwd=tmp)
        assert proc.returncode == 0, (proc.stdout + proc.stderr)[-3000:]
        with np.load(out) as d:
            images, names, renders = d["images"], list(d["names"]), d["renders"]
    # The RSM engine rendered each (two materials, a light, a world), as previews.
    assert names == ["Red", "Blue", "Preview Light", "Preview World"]
    assert renders.all() and len(renders) >= 4
    assert images.shape == (4, 128, 128, 4)
    centre = {name: img[48:80, 48:80, :3].mean(axis=(0, 1)) for name, img in zip(names, images)}
    light_std = float(images[2][..., :3].std())
    centre["World"] = centre["Preview World"]
    bh.record("previews", red=str(centre["Red"].round(3)), blue=str(centre["Blue"].round(3)),
              world=str(centre["World"].round(3)), light_std=light_std)
    # The sphere in the middle has the material's colour (display values): measured red
    # (0.83, 0.34, 0.34), blue (0.34, 0.47, 0.83); the world preview shows the world's blue.
    red, blue, world = centre["Red"], centre["Blue"], centre["World"]
    assert red[0] > 1.8 * red[2] and blue[2] > 1.5 * blue[1] and blue[2] > 1.8 * blue[0]
    assert world[2] > 1.5 * world[0]
    # The light's preview is lit, not flat: measured standard deviation 0.147 at 5 W.
    assert light_std > 0.02
    output = proc.stdout + proc.stderr
    assert "Error:" not in output and "RSM internal error" not in output, output[-3000:]
