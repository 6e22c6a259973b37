"""Geometry that is not a plain mesh reaches the core through the evaluated depsgraph (curves,
text, metaballs, geometry nodes, collection instances at their own matrices), and object
visibility is Cycles': hidden objects are left out, holdout objects are holes (alpha 0), and
objects invisible to the camera still cast their shadow. Checked against Cycles' picture of the
same scene, object by object, in both Blenders.
"""

import numpy as np
import pytest

import blender_harness as bh
import feature_harness as fh
import render_report

pytestmark = pytest.mark.blender

RES = 100  # 10 pixels per metre
_cache = {}


def _render(blender, engine):
    if (blender, engine) not in _cache:
        _cache[(blender, engine)] = fh.render(blender, "geometry_types", engine, RES,
                                              ("use_pass_diffuse_color",), samples=16)
    return _cache[(blender, engine)]


def _regions(meta):
    xy = fh.pixel_world_xy(meta, RES)
    return {name: (np.abs(xy[..., 0] - x) < 0.9) & (np.abs(xy[..., 1] - y) < 0.9)
            for name, (x, y) in meta["info"]["objects"].items()}


def _figures(passes, regions):
    # Red objects (green 0.1) on a white floor (green 0.8): the colour pass's green channel
    # gives the share of each pixel an object covers, whose sum is the object's area in pixels
    # (holes have no colour and are counted apart).
    alpha = passes["Combined"][..., 3]
    share = np.clip((0.8 - passes["DiffCol"][..., 1]) / 0.7, 0.0, 1.0) * (alpha > 0.5)
    hole = alpha < 0.5
    dark = passes["Combined"][..., 0] < 0.3  # the lit floor and the red tops are 0.76
    return {name: dict(covered=float(share[m].sum()), hole=int((hole & m).sum()),
                       dark=int((dark & m).sum())) for name, m in regions.items()}


def test_geometry_types_and_visibility_match_cycles(blender):
    rsm, meta = _render(blender, "RSM")
    cycles, _ = _render(blender, "CYCLES")
    regions = _regions(meta)
    r, c = _figures(rsm, regions), _figures(cycles, regions)
    render_report.add(f"geometry_types [{bh.BLENDER_IDS[blender]}]", rsm["Combined"],
                      cycles["Combined"], {}, None)
    for name in r:
        bh.record("geometry-object", blender=blender, object=name,
                  **{f"rsm_{k}": v for k, v in r[name].items()},
                  **{f"cycles_{k}": v for k, v in c[name].items()})
    # Every kind is drawn where Cycles draws it; pixel counts differ only at silhouettes,
    # whose partly covered pixels the two sample differently (Cycles' 16 samples cover a pixel
    # in steps of 1/16; each object's areas are recorded as geometry-object in
    # tests/out/figures.txt).
    for name in ("Curve", "Text", "Metaball", "GeoNodes", "Instance A", "Instance B"):
        assert r[name]["covered"] >= 10, name
        assert abs(r[name]["covered"] - c[name]["covered"]) <= 0.05 * c[name]["covered"] + 1, name
        assert r[name]["hole"] == 0, name
    # The scaled instance (0.5) covers a quarter of the other one's pixels.
    ratio = r["Instance B"]["covered"] / r["Instance A"]["covered"]
    assert 0.2 < ratio < 0.3  # a quarter, less what its silhouette's pixels lose (16 px of 64)
    # Hidden: nothing there, the floor lit.
    assert r["Hidden"]["covered"] < 0.5 and r["Hidden"]["dark"] == 0
    # Holdout, of the object or of its collection in the view layer: a hole in the image where
    # Cycles has one (of 64 and 36 pixels, the same in both engines today).
    for name in ("Holdout", "Holdout collection"):
        assert r[name]["hole"] >= 30, name
        assert abs(r[name]["hole"] - c[name]["hole"]) <= 4, name
    # Unseen by the camera: the floor shows, darkened by the box's own shadow, as in Cycles.
    assert r["Unseen"]["covered"] < 0.5 and r["Unseen"]["hole"] == 0
    assert r["Unseen"]["dark"] >= 40
    assert abs(r["Unseen"]["dark"] - c["Unseen"]["dark"]) <= 0.1 * c["Unseen"]["dark"] + 2
