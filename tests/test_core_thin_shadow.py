"""Hard shadows of occluders thinner than a shadow-map texel: a 2 mm bar under a sun whose map is
fitted to a 4 m view (texels of about 4 mm), at every rotation about the vertical.

The exact shadow of a convex box under a sun is the convex hull of its corners projected along
the sun's direction onto the ground; its area is compared with the darkening the render shows
(the sum over pixels of 1 - L / L_lit, times the pixel's area).
"""

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from rsm_render import core
import core_scenes as cs
import figure_table

WIDTH = 0.002          # m, the bar's square cross-section
LENGTH = 1.6           # m
HEIGHT = 0.3           # m, of the bar's centre above the ground
HALF_VIEW = 2.0        # m, half the camera's view (and of the sun map's)
RES = 1024
ALBEDO, SUN = 0.8, 3.0
ELEVATION, AZIMUTH = np.radians(50.0), np.radians(30.0)
TO_SUN = np.array([np.cos(ELEVATION) * np.cos(AZIMUTH), np.cos(ELEVATION) * np.sin(AZIMUTH),
                   np.sin(ELEVATION)])


def bar_corners(angle):
    c, s = np.cos(angle), np.sin(angle)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    h = np.array([LENGTH / 2, WIDTH / 2, WIDTH / 2])
    signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
    return (signs * h) @ rot.T + np.array([0.0, 0.0, HEIGHT])


def scene(angle):
    b = cs.SceneBuilder()
    ground = b.material((ALBEDO,) * 3)
    bar = b.material((ALBEDO,) * 3)
    b.quad((-3.0, -3.0, 0.0), (6.0, 0.0, 0.0), (0.0, 6.0, 0.0), ground)
    first = sum(len(p) for p in b.positions)
    b.box((-LENGTH / 2, -WIDTH / 2, HEIGHT - WIDTH / 2), (LENGTH / 2, WIDTH / 2, HEIGHT + WIDTH / 2),
          bar)
    c, s = np.cos(angle), np.sin(angle)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    offset = np.array([0.0, 0.0, HEIGHT])
    for i in range(len(b.positions)):
        if sum(len(p) for p in b.positions[:i]) >= first:
            b.positions[i] = (b.positions[i] - offset) @ rot.T + offset
            b.normals[i] = b.normals[i] @ rot.T
    b.light(core.LIGHT_SUN, (SUN,) * 3, matrix=cs.look_at(TO_SUN, (0.0, 0.0, 0.0)))
    sc = b.scene(cs.orthographic((0.0, 0.0, 5.0), (0.0, 0.0, 0.0), HALF_VIEW, clip=(0.1, 10.0)))
    # The camera sees the ground only: the bar's own top would hide part of its shadow.
    sc["mat_flags"] = np.array([0, core.MAT_CAMERA_HIDDEN], dtype=np.int32)
    return sc


def exact_area(angle):
    p = bar_corners(angle)
    ground = p[:, :2] - p[:, 2:3] * (TO_SUN[:2] / TO_SUN[2])
    return ConvexHull(ground).volume  # in 2D, the hull's area


@pytest.mark.parametrize("degrees", range(0, 180, 15))
def test_thin_bar_casts_its_whole_shadow(degrees):
    angle = np.radians(degrees)
    r = core.render(scene(angle), {"width": RES, "height": RES, "indirect": 0},
                    outputs=["direct"])
    L = r["direct"].mean(axis=-1)
    lit = ALBEDO / np.pi * SUN * TO_SUN[2]
    assert np.isfinite(L).all() and L.max() <= lit * (1 + 1e-4)
    pixel_area = (2.0 * HALF_VIEW / RES) ** 2
    area = float(np.sum(1.0 - L / lit)) * pixel_area
    exact = exact_area(angle)
    print(f"bar at {degrees:3d} deg: shadow {area * 1e4:.3f} cm^2, exact {exact * 1e4:.3f} cm^2, "
          f"ratio {area / exact:.4f}")
    # Against the table (tests/figures.json); without the rays, a bar along the map's texel rows
    # cast none of its shadow.
    msg = figure_table.check(f"core/thin_bar_shadow/{degrees}", "area_over_exact", "core",
                             area / exact, bound="both")
    assert not msg, msg
