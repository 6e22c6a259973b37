"""Esc stops a render within half a second at any moment, in every stage: the render plan, the
shadow maps and RSMs of many lights, the gather and the shading.

The scenes have 64 lights on about 200k triangles: the one the issue measured, with 64 point
lights (six cube faces each for the shadow map and for the RSM), for the longest silence
between progress calls, and for the 50 cancelled renders 16 point lights and 48 spots (one
face each), so that they stay within a minute. The images are tiny; the per-triangle work of
the plan and the light maps, which is what ignored Esc, does not shrink with them.
"""

import math
import time

import numpy as np
import pytest

import core_scenes as cs
from rsm_render import core

LATENCY_S = 0.5
INSTANTS = 50
SETTINGS = dict(width=32, height=32, aa_samples=1, samples=16, map_size=16, shadow_map_size=64)


def many_lights_dense_room(n_points, shuffled=False):
    """The Cornell box with walls of 199,716 triangles and 64 lights in two rings: n_points
    point lights, the others spots pointing down. shuffled: the triangles in random order, so
    that no run of consecutive triangles is small in space (the plan's bound then passes over
    none: its most work)."""
    sc = cs.cornell_box("point", power=40.0, subdivide=129)
    if shuffled:
        order = np.random.default_rng(3).permutation(len(sc["triangles"]))
        sc["triangles"] = sc["triangles"][order]
        sc["tri_material"] = np.asarray(sc["tri_material"])[order]
    rows = [sc["lights"][0]]
    for i in range(1, 64):
        a = 2.0 * math.pi * i / 63.0
        r, z = (0.6, 1.6) if i % 2 else (0.35, 1.2)
        kind = core.LIGHT_POINT if i < n_points else core.LIGHT_SPOT
        rows.append(core.light_row(kind, (40.0,) * 3, spot_size=math.radians(90.0),
                                   position=(r * math.cos(a), r * math.sin(a), z)))
    sc["lights"] = np.stack(rows)
    assert len(sc["triangles"]) > 190_000 and len(sc["lights"]) == 64
    return core.pack_scene(sc) | {"camera": sc["camera"]}


@pytest.fixture(scope="module")
def point_lights():
    return many_lights_dense_room(64, shuffled=True)


@pytest.fixture(scope="module")
def mixed_lights():
    return many_lights_dense_room(16)


def _render(scene, cancel_after=None):
    """Renders; returns (seconds, cancelled, largest gap between progress calls in s). With
    cancel_after, the progress callback asks to stop from that many seconds on."""
    calls = []
    start = time.perf_counter()

    def progress(fraction):
        now = time.perf_counter()
        calls.append(now)
        return cancel_after is not None and now - start >= cancel_after

    cancelled = False
    try:
        core.render(scene, SETTINGS, progress=progress, outputs=["combined"])
    except core.Cancelled:
        cancelled = True
    end = time.perf_counter()
    ticks = [start] + calls + [end]
    return end - start, cancelled, max(b - a for a, b in zip(ticks, ticks[1:])), calls


def test_progress_is_reported_through_every_stage(point_lights):
    total, cancelled, gap, calls = _render(point_lights)
    assert not cancelled
    # Every stage reports, so the callback is never silent for long: Esc is asked often.
    assert gap < 0.25, f"no progress call for {gap:.2f} s of a {total:.1f} s render"
    assert len(calls) > total / 0.25


def test_cancel_at_random_instants_returns_quickly(mixed_lights):
    scene = mixed_lights
    total, _, _, _ = _render(scene)
    rng = np.random.default_rng(17)
    late, latencies = [], []
    for t in rng.uniform(0.0, total, INSTANTS):
        seconds, cancelled, _, _ = _render(scene, cancel_after=t)
        # A render that ends on its own before t kept nobody waiting (its latency is < 0).
        latency = seconds - t
        latencies.append(latency)
        if latency > LATENCY_S:
            late.append((round(t, 2), round(latency, 2), cancelled))
    print(f"render {total:.2f} s; cancel latency median {np.median(latencies):.3f} s, "
          f"max {max(latencies):.3f} s")
    assert not late, f"cancel requests (instant s, latency s, cancelled) answered late: {late}"
